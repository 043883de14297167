"""The ``[consent]`` table of the study file: what the participant is told about the study.

A ``[consent]`` table either gives the lab's whole information text (``text``) or fills the
lines the default consent page leaves out::

    [consent]
    contact = "Dr. A. Researcher, a.researcher@lab.example.org"
    duration_minutes = 25                 # or one per session: [20, 10]
    ethics_reference = "UREC 2026/114"
    data_handling = "The data are kept for ten years on the university's servers."
    # text = '''...'''                    # the lab's own text instead of the default's

``contact`` is who a participant can turn to: an email address or a sentence ("Dr Jane Roe,
Robotics Lab, +49 30 1234567"), the same in every language. The consent page shows it, and
the pages that end a participant's way in the study (an invalid return link, the end of a
study) name it, so nobody is left with an error and no one to ask.

``text`` and ``data_handling`` are written in the study's ``language``, or as a table with one
text per language the study offers (``text = {en = "...", de = "..."}``). ``text`` is plain
paragraphs, a blank line between two; a line that starts with ``- `` is an item of a list.
The checkbox, the recruiter id line and the contact, duration and ethics lines stay under the
lab's text, so that a participant always reads whom to ask and what they agree to.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

# One address and nothing else: such a contact is written as a mailto: link.
EMAIL = re.compile(r"^[^@\s<>\"]+@[^@\s<>\"]+\.[^@\s<>\"]+$")
CONTACT_MAX_LENGTH = 300
ConsentLine = Annotated[str, Field(min_length=1, max_length=500)]
ConsentText = Annotated[str, Field(min_length=1, max_length=20000)]
Minutes = Annotated[int, Field(ge=1, le=600)]
Translatable = ConsentText | dict[str, ConsentText]


class ConsentDesign(BaseModel):
    """The ``[consent]`` table (every key optional: without it, the default page as it is)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    contact: str | None = Field(
        default=None,
        max_length=CONTACT_MAX_LENGTH,
        description="Who participants can contact about the study: an email address or a "
        "sentence; the consent page, the error pages and the end of the study name it.",
    )
    duration_minutes: Minutes | tuple[Minutes, ...] | None = None
    ethics_reference: ConsentLine | None = None
    data_handling: Translatable | None = None
    text: Translatable | None = None

    @field_validator("contact")
    @classmethod
    def _not_blank(cls, contact: str | None) -> str | None:
        if contact is not None and not contact.strip():
            raise ValueError("must say who to contact (an email address or a sentence), got ''")
        return None if contact is None else contact.strip()

    @property
    def contact_email(self) -> str | None:
        """The contact when it is a single email address (the pages link it), else None."""
        if self.contact is not None and EMAIL.match(self.contact):
            return self.contact
        return None

    def text_in(self, language: str) -> tuple[Block, ...] | None:
        """The lab's own text in ``language`` as paragraphs and lists, or None."""
        text = _in_language(self.text, language)
        return None if text is None else blocks_of(text)

    def data_handling_in(self, language: str) -> str | None:
        return _in_language(self.data_handling, language)

    def sessions_minutes(self) -> tuple[int, ...]:
        """The minutes of each session, when the table gives them per session (else ())."""
        return self.duration_minutes if isinstance(self.duration_minutes, tuple) else ()


def _in_language(value: str | dict[str, str] | None, language: str) -> str | None:
    if isinstance(value, dict):
        return value[language]
    return value


def consent_problem(
    consent: ConsentDesign, language: str, languages: tuple[str, ...], sessions_total: int
) -> tuple[tuple[int | str, ...], str] | None:
    """Where and why ``consent`` does not fit the study: a text by language that misses one
    of the study's languages or names another, minutes per session for other sessions."""
    offered = languages or (language,)
    for key in ("text", "data_handling"):
        value = getattr(consent, key)
        if not isinstance(value, dict):
            continue
        unknown = sorted(set(value) - set(offered))
        if unknown:
            return (
                ("consent", key, unknown[0]),
                f"{unknown[0]!r} is not a language of the study; its languages: {list(offered)}",
            )
        missing = [tag for tag in offered if tag not in value]
        if missing:
            return (
                ("consent", key),
                f"gives no text in {missing[0]!r}, a language of the study (one text per "
                f"language: {list(offered)})",
            )
    minutes = consent.sessions_minutes()
    if minutes and len(minutes) != sessions_total:
        return (
            ("consent", "duration_minutes"),
            f"gives {len(minutes)} durations for a study of {sessions_total} session(s): give "
            "one per session, or one number for the whole study",
        )
    return None


@dataclass(frozen=True)
class Block:
    """A paragraph (one string) or a list (its items) of the lab's consent text."""

    kind: Literal["paragraph", "list"]
    lines: tuple[str, ...]


LIST_ITEM = "- "


def blocks_of(text: str) -> tuple[Block, ...]:
    """Plain paragraphs (a blank line between two) and lists (lines starting with ``- ``).

    The text is shown escaped: it is the lab's words, never markup of the page.
    """
    blocks: list[Block] = []
    for chunk in text.replace("\r\n", "\n").split("\n\n"):
        lines = [line.strip() for line in chunk.strip().splitlines() if line.strip()]
        if not lines:
            continue
        if lines[0].startswith(LIST_ITEM):
            # A line that does not start an item goes on with the item above it.
            items: list[str] = []
            for line in lines:
                if line.startswith(LIST_ITEM):
                    items.append(line.removeprefix(LIST_ITEM).strip())
                else:
                    items[-1] = f"{items[-1]} {line}"
            blocks.append(Block("list", tuple(items)))
        else:
            blocks.append(Block("paragraph", (" ".join(lines),)))
    return tuple(blocks)
