"""The words the participant pages' scripts show, translated on the server.

A page carries the messages of its scripts as a JSON block (``<script type="application/json"
id="messages">``: data, never executed, so the site's no-inline-script policy allows it);
``static/js/messages.js`` reads them. They are grouped by page so that a page carries only
what its own scripts say: a trial that is not guided must not mention the score, even in
its data. ``%(name)s`` is filled in by the script (Python's format, which translators'
tools check).

``N_`` only marks a msgid for extraction; :func:`script_messages` translates it.
"""

from __future__ import annotations

from collections.abc import Iterable
from gettext import NullTranslations


def N_(message: str) -> str:
    return message


# The API client, the status banner and the drawings: every page that loads scripts.
COMMON = {
    "error.unreachable": N_("The server could not be reached. Please check your connection."),
    "error.server": N_("The server had a problem (error %(status)s). Please try again."),
    "error.too_many_requests": N_(
        "Too many requests in a short time. Please wait a moment and try again."
    ),
    "error.refused": N_("The server refused the request (error %(status)s)."),
    # TRANSLATORS: the status banner: %(action)s is what was being done ("Submitting"),
    # %(reason)s an error message ("The server could not be reached. ...").
    "status.failed": N_("%(action)s failed: %(reason)s"),
    # TRANSLATORS: shown (and read once by screen readers) while the page resends by itself
    # what the server could not store because its database is briefly unavailable.
    "status.unavailable": N_(
        "The study is briefly unavailable. Everything you entered is kept on this page, "
        "and it is sent by itself as soon as the study is back."
    ),
    "action.load_movement": N_("Loading the movement"),
    "unit.degrees": N_("%(angle)s°"),
    "unit.velocity": N_("%(velocity)s rad/s"),
    # TRANSLATORS: read aloud by screen readers for an angle slider.
    "spoken.angle": N_("%(angle)s degrees"),
    # TRANSLATORS: read aloud by screen readers for a velocity slider; %(direction)s is
    # "clockwise", "anticlockwise" or "at rest".
    "spoken.velocity": N_("%(velocity)s radians per second %(direction)s"),
    "direction.clockwise": N_("clockwise"),
    "direction.anticlockwise": N_("anticlockwise"),
    "direction.at_rest": N_("at rest"),
    # TRANSLATORS: one via point in words: "90°, 2.0 rad/s anticlockwise".
    "point.description": N_("%(angle)s°, %(velocity)s rad/s %(direction)s"),
}

SCRIPT_MESSAGES: dict[str, dict[str, str]] = {
    "common": COMMON,
    "consent": {
        "consent.missing": N_(
            "Please tick the box to agree before you start. Without consent you cannot take part."
        ),
        "consent.already_started": N_(
            "This study link has already been used to start the study, so it cannot start "
            "again. If you started in another browser or tab, please continue there."
        ),
        "consent.invalid_link": N_(
            "This study link is not valid. Please open the study again from the site that "
            "invited you."
        ),
        "action.start_study": N_("Starting the study"),
    },
    "instructions": {
        # TRANSLATORS: read aloud by screen readers when a practice task is completed.
        "task.done": N_("Done."),
    },
    "study": {
        # TRANSLATORS: the clock under the movement's animation; %(seconds)s is e.g. "1.25".
        "clock": N_("t = %(seconds)s s"),
        "action.save_sliders": N_("Saving your sliders"),
        "action.submit": N_("Submitting"),
        "submit.busy": N_("Submitting…"),
        # TRANSLATORS: a line of the confirmation before submitting: "Via point 1: 90°, ...".
        "summary.item": N_("Via point %(index)s: %(point)s"),
    },
    # An actions trial (SPEC 7): the given states one at a time and the action at each.
    "actions": {
        "clock": N_("t = %(seconds)s s"),
        "action.save_actions": N_("Saving your actions"),
        "action.submit": N_("Submitting"),
        "submit.busy": N_("Submitting…"),
        # TRANSLATORS: the heading over the given state shown: "State 2 of 5".
        "actions.state_of": N_("State %(index)s of %(total)s"),
        # TRANSLATORS: what the drawing shows, for screen readers: "State 2 of 5: 90°,
        # 1.0 rad/s clockwise. Your action: 3.0 N·m anticlockwise."
        "actions.state_description": N_(
            "State %(index)s of %(total)s: %(state)s. Your action: %(action)s."
        ),
        # TRANSLATORS: a line of the confirmation before submitting: "State 1: 3.0 N·m ...".
        "actions.summary_item": N_("State %(index)s: %(action)s"),
        "unit.torque": N_("%(torque)s N·m"),
        # TRANSLATORS: a torque in words; %(direction)s is "clockwise", "anticlockwise" or
        # "no torque".
        "torque.description": N_("%(torque)s N·m %(direction)s"),
        "torque.none": N_("no torque"),
        # TRANSLATORS: the arm's force in words: its strength and its two components.
        "force.description": N_("%(force)s N (x = %(fx)s N, y = %(fy)s N)"),
    },
    # Only an actions trial that shows the optimal action carries these.
    "optimal_action": {
        "action.confirm": N_("Confirming your action"),
        "optimal.confirmed": N_("Confirmed"),
        # TRANSLATORS: %(states)s lists the states' numbers: "2, 4".
        "optimal.confirm_all": N_(
            "Please confirm your action at every state before you submit. Not confirmed yet: "
            "state %(states)s."
        ),
        # TRANSLATORS: read after the state and the participant's action, once confirmed.
        "optimal.description": N_("The optimal action here: %(action)s."),
    },
    # The replay of the learnt movement: only the replay page carries these.
    "replay": {
        # The same clock as under the trial's movement.
        "clock": N_("t = %(seconds)s s"),
        "action.load_learnt": N_("Loading what the robot learned"),
        "action.continue": N_("Continuing"),
        "replay.diverged": N_(
            "The learned movement became unstable: the robot could not learn a steady "
            "movement from these via points."
        ),
        "replay.leaves_range": N_(
            "The learned movement goes outside the range of the movement to teach."
        ),
        # TRANSLATORS: the pendulum's learnt movement spins; %(turns)s is a whole number.
        "replay.turns": N_(
            "The learned movement goes outside the range of the movement to teach: the "
            "pendulum swings over the top and keeps going round (full turns: %(turns)s)."
        ),
        # TRANSLATORS: where the study shows it; E_RMSE is the measure's name in the study.
        "replay.e_rmse": N_(
            "Error of the learned movement (E_RMSE, its mean distance from the movement to "
            "teach; 0 would be perfect): %(value)s"
        ),
        "replay.summary.close": N_(
            "In short: the learned movement stays close to the movement to teach."
        ),
        "replay.summary.partly": N_(
            "In short: the learned movement follows the movement to teach only in part."
        ),
        "replay.summary.far": N_(
            "In short: the learned movement is no closer to the movement to teach than a "
            "robot that stayed where it started."
        ),
    },
    "questionnaire": {
        "action.save_answers": N_("Saving your answers"),
        "action.submit_answers": N_("Submitting your answers"),
        "answer.required": N_("Please answer this question."),
        "answer.invalid": N_("Please check this answer: it is not one the question accepts."),
        # TRANSLATORS: above the list of every required question left unanswered.
        "answers.missing": N_("Please answer these questions before you submit:"),
        # TRANSLATORS: above the list of the questions unanswered or with an answer the
        # question does not accept (a number out of its bounds).
        "answers.to_check": N_("Please answer or check these questions before you submit:"),
    },
    "guidance": {
        "action.check_score": N_("Checking the score"),
    },
    # The two-link arm's drawing and inputs (pages of a study whose robot is the arm).
    "arm": {
        "unit.metres": N_("%(value)s m"),
        "unit.metres_per_second": N_("%(value)s m/s"),
        # TRANSLATORS: read aloud by screen readers for a position slider of the arm.
        "spoken.metres": N_("%(value)s metres"),
        # TRANSLATORS: read aloud by screen readers for a velocity slider of the arm.
        "spoken.metres_per_second": N_("%(value)s metres per second"),
        # TRANSLATORS: one via point of the arm in words: where its hand is and its velocity.
        "arm.point.description": N_(
            "hand at x = %(px)s m, y = %(py)s m, moving at x = %(pxd)s m/s, y = %(pyd)s m/s"
        ),
        # TRANSLATORS: beside a position slider of the arm that was pushed past its reach:
        # "1.80 m is out of reach here (the arm reaches 2.0 m from its base): held at 1.78 m
        # ...". Each value comes with its unit.
        "arm.held": N_(
            "%(wanted)s is out of reach here (the arm reaches %(reach)s from its base): held "
            "at %(held)s, until the other coordinate leaves room for %(wanted)s again."
        ),
    },
    "done": {
        "copy.done": N_("Copied."),
        "copy.failed": N_("Select the code and copy it with your keyboard."),
    },
}


def script_messages(pages: Iterable[str], translations: NullTranslations) -> dict[str, str]:
    """The common messages and those of ``pages`` (keys of SCRIPT_MESSAGES), translated."""
    chosen = {**COMMON}
    for page in pages:
        chosen.update(SCRIPT_MESSAGES[page])
    return {key: translations.gettext(message) for key, message in chosen.items()}
