"""The ``teachlab`` command line.

Each sub-command imports what it needs only when it runs, so ``teachlab study`` does not
load the web stack and ``teachlab --help`` answers at once. A mistyped option or value is
reported by argparse with exit status 2; a failure the user can fix (a missing file, a bad
study design) is reported as one line on stderr with exit status 1, never a traceback.
"""

from __future__ import annotations

import argparse
import functools
import logging
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sqlalchemy import Engine

    from app.config import Settings
    from app.design import StudyDesign


class CommandError(Exception):
    """A failure to report to the user as one line, with exit status 1."""


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a number >= 1, got {value}")
    return value


def _non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text}")
    return value


def _write_outputs(out: Path, write: Callable[[], Iterable[Path]]) -> int:
    """Run ``write`` (which fills ``out``), print every file it wrote; exit status 0.

    A ValueError (the data cannot make the files) or an OSError (``out`` cannot be written)
    becomes a one-line CommandError.
    """
    try:
        written = list(write())
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    except OSError as exc:
        raise CommandError(f"cannot write to {out}: {exc.strerror}") from None
    for path in written:
        print(path)
    return 0


# --- study -------------------------------------------------------------------------------


def _add_study(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "study",
        help="reproduce the paper's simulation study (tables, CSV, figure), or a robot's",
        description="Reproduce the figure 'Error in behaviour reproduced by the learner and "
        "learnt model': E_RMSE and E_l2 against the angle w between the feature vectors. "
        "With --robot arm: the index against E_RMSE over random demonstration sets "
        "(SPEC section 6).",
    )
    p.add_argument(
        "--robot", default="pendulum", help="the learner robot: pendulum (the paper's) or arm"
    )
    p.add_argument(
        "--trials", type=_positive_int, default=None, help="pendulum: trials per (skill, sigma, w)"
    )
    p.add_argument(
        "--sets",
        type=_positive_int,
        default=None,
        help="other robots: random demonstration sets (default 10000)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the noise draws")
    p.add_argument(
        "--skills", nargs="+", default=None, metavar="SKILL", help="default S1 S2 or A1 A2"
    )
    p.add_argument(
        "--sigmas", nargs="+", type=_non_negative_float, default=[0.05, 0.1, 0.15], metavar="SIGMA"
    )
    p.add_argument("--out", type=Path, default=Path("study-out"), help="folder for the files")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(run=_run_study)


@contextmanager
def _progress_bar(total: int, enabled: bool) -> Iterator[Callable[[int], None] | None]:
    if not enabled:
        yield None
        return
    from tqdm import tqdm

    bar = tqdm(total=total, unit="rollout", desc="study", file=sys.stderr)

    def advance(done: int) -> None:
        bar.update(done)

    try:
        yield advance
    finally:
        bar.close()


def _run_study(args: argparse.Namespace) -> int:
    from app.teaching.robots import get_robot
    from app.teaching.skills import get_skill

    try:
        robot = get_robot(args.robot)
    except KeyError as exc:
        raise CommandError(str(exc.args[0])) from None
    if robot.name != "pendulum":
        return _run_index_study(args)
    if args.sets is not None:
        raise CommandError("--sets applies to --robot arm (and other robots), not the pendulum")
    from app.teaching.study import StudyConfig, run_study, write_study_outputs

    try:
        skills = [get_skill(name) for name in args.skills or ["S1", "S2"]]
    except KeyError as exc:
        raise CommandError(str(exc.args[0])) from None
    try:
        config = StudyConfig(
            skills=tuple(skills),
            sigmas=tuple(args.sigmas),
            trials=500 if args.trials is None else args.trials,
            seed=args.seed,
        )
        for skill in skills:
            if skill.robot != "pendulum":
                raise ValueError(f"skill {skill.name} is of the {skill.robot}, not the pendulum")
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    with _progress_bar(config.n_rollouts, not args.no_progress) as progress:
        result = run_study(config, progress=progress)
    return _write_outputs(args.out, lambda: write_study_outputs(result, args.out))


def _run_index_study(args: argparse.Namespace) -> int:
    from app.teaching.index_study import (
        IndexStudyConfig,
        run_index_study,
        write_index_study_outputs,
    )
    from app.teaching.skills import SKILLS, get_skill

    if args.trials is not None:
        raise CommandError("--trials applies to the pendulum; use --sets for the arm")
    names = args.skills or [name for name, skill in SKILLS.items() if skill.robot == args.robot]
    try:
        skills = [get_skill(name) for name in names]
    except KeyError as exc:
        raise CommandError(str(exc.args[0])) from None
    try:
        for skill in skills:
            if skill.robot != args.robot:
                raise ValueError(
                    f"skill {skill.name} is of the {skill.robot}, not the {args.robot}"
                )
        config = IndexStudyConfig(
            skills=tuple(skills),
            sigmas=tuple(args.sigmas),
            n_sets=10_000 if args.sets is None else args.sets,
            seed=args.seed,
        )
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    with _progress_bar(config.n_rollouts, not args.no_progress) as progress:
        result = run_index_study(config, progress=progress)
    return _write_outputs(args.out, lambda: write_index_study_outputs(result, args.out))


# --- migrate and serve ---------------------------------------------------------------------


def _migrate(database_url: str) -> None:
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import SQLAlchemyError

    from app.db import migrate_to_head

    try:
        migrate_to_head(database_url)
    except SQLAlchemyError as exc:
        shown = make_url(database_url).render_as_string(hide_password=True)
        reason = getattr(exc, "orig", None) or exc
        raise CommandError(f"cannot migrate the database {shown}: {reason}") from None


def _add_migrate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "migrate",
        help="bring the database (TEACHLAB_DATABASE_URL) up to the latest schema",
        description="Apply every pending Alembic migration to TEACHLAB_DATABASE_URL.",
    )
    p.set_defaults(run=_run_migrate)


def _run_migrate(args: argparse.Namespace) -> int:
    from app.config import get_settings

    _migrate(get_settings().database_url)
    return 0


def _port(text: str) -> int:
    value = _positive_int(text)
    if value > 65535:
        raise argparse.ArgumentTypeError(f"expected a port in 1..65535, got {value}")
    return value


# A participant pauses between requests (watching, moving sliders) for longer than
# uvicorn's default 5 s; closing idle connections that early makes the browser's next
# request race the close. 75 s is nginx's default keep-alive.
KEEP_ALIVE_SECONDS = 75


def _add_serve(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "serve",
        help="run the study server (migrates the database first)",
        description="Migrate the database to the latest schema, then serve the participant "
        "pages, the API and the experimenter's dashboard with uvicorn.",
    )
    p.add_argument("--host", help="address to listen on (default: TEACHLAB_HOST, 127.0.0.1)")
    p.add_argument("--port", type=_port, help="port (default: TEACHLAB_PORT, 8000)")
    p.add_argument(
        "--workers",
        type=_positive_int,
        default=1,
        help="worker processes (default 1; more than one wants PostgreSQL)",
    )
    p.set_defaults(run=_run_serve)


def _run_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from app.config import get_settings
    from app.design import DesignError
    from app.main import create_app

    settings = get_settings()
    try:
        app = create_app(settings)
    except DesignError as exc:
        raise CommandError(str(exc)) from None
    _migrate(settings.database_url)
    host, port = args.host or settings.host, args.port or settings.port
    _announce_admin_token(settings, host, port)
    run = functools.partial(
        uvicorn.run,
        host=host,
        port=port,
        log_level=settings.log_level,
        log_config=_log_config(settings.log_level),
        timeout_keep_alive=KEEP_ALIVE_SECONDS,
    )
    if args.workers == 1:
        run(app)
    else:
        # Each worker process builds its own app (and engine) from the same environment.
        run("app.main:create_app", factory=True, workers=args.workers)
    return 0


def _log_config(level: str) -> dict[str, Any]:
    """uvicorn's logging configuration, with teachlab's own lines (a database fault and its
    end) on stderr beside uvicorn's.

    Given to uvicorn rather than applied here, so that it takes effect in the server (each
    worker included) and nothing changes the logging of a process that only builds the
    command, such as a test.
    """
    import copy

    from uvicorn.config import LOGGING_CONFIG

    config = copy.deepcopy(LOGGING_CONFIG)
    config["formatters"]["teachlab"] = {"format": "%(asctime)s %(levelname)s %(name)s: %(message)s"}
    config["handlers"]["teachlab"] = {
        "class": "logging.StreamHandler",
        "formatter": "teachlab",
        "stream": "ext://sys.stderr",
    }
    numeric = logging.getLevelName(level.upper())  # uvicorn's "trace" is not Python's
    config["loggers"]["app"] = {
        "handlers": ["teachlab"],
        "level": numeric if isinstance(numeric, int) else logging.DEBUG,
        "propagate": False,
    }
    return config


def _announce_admin_token(settings: Settings, host: str, port: int) -> None:
    """Print the experimenter's sign-in: the link with the token only at the first start."""
    from app.services.admin_auth import (
        AdminTokenError,
        announce_admin_token,
        load_admin_token,
        local_base_url,
    )

    try:
        token = load_admin_token(settings)
    except AdminTokenError as exc:
        raise CommandError(str(exc)) from None
    base_url = settings.public_url or local_base_url(host, port)
    print(announce_admin_token(token, base_url), flush=True)


# --- backup and verify ----------------------------------------------------------------------


def _add_database_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--db", metavar="URL", help="database URL (default: TEACHLAB_DATABASE_URL)")


def _database_url(args: argparse.Namespace) -> str:
    from app.config import get_settings

    return args.db or get_settings().database_url


def _add_backup(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "backup",
        help="copy a live SQLite study database consistently",
        description="Copy the SQLite database with SQLite's online backup API: one "
        "consistent snapshot, taken while the server keeps running.",
    )
    p.add_argument("--out", type=Path, required=True, metavar="FILE", help="the copy to write")
    _add_database_option(p)
    p.set_defaults(run=_run_backup)


def _run_backup(args: argparse.Namespace) -> int:
    from app.services.integrity import IntegrityError, backup_sqlite

    try:
        result = backup_sqlite(_database_url(args), args.out)
    except IntegrityError as exc:
        raise CommandError(str(exc)) from None
    except OSError as exc:
        raise CommandError(f"cannot write {args.out}: {exc.strerror}") from None
    print(f"copied {result.source} to {result.copy} ({result.pages} pages, integrity ok)")
    return 0


def _add_restore(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "restore",
        help="check a backup and bring it up as the live SQLite database",
        description="Check a backup (SQLite's integrity check, its schema version, and "
        "teachlab verify: every submission recomputes and the event chain is whole), then "
        "rename it over the live database in one atomic step. The replaced database is kept "
        "beside it as NAME.before-restore-TIME. Stop the server first: a database another "
        "process has open is refused.",
    )
    p.add_argument(
        "--from", dest="source", type=Path, required=True, metavar="FILE", help="the backup"
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="replace the database even though another process seems to have it open",
    )
    _add_database_option(p)
    p.set_defaults(run=_run_restore)


def _run_restore(args: argparse.Namespace) -> int:
    from app.services.restore import RestoreRefused, restore_sqlite

    try:
        result = restore_sqlite(args.source, _database_url(args), force=args.force)
    except RestoreRefused as exc:
        raise CommandError(f"{exc}; the live database is unchanged") from None
    except OSError as exc:
        raise CommandError(f"cannot restore {args.source}: {exc}") from None
    report = result.report
    print(
        f"restored {result.backup} as {result.database}: {report.submissions} submissions "
        f"recomputed, {report.events} events checked (chain head {report.chain_head}), "
        f"schema {result.backup_revision}"
    )
    if result.replaced_kept_as is not None:
        print(f"the database it replaced is kept as {result.replaced_kept_as}")
    return 0


def _add_verify(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "verify",
        help="recompute every submission and check the event log's hash chain",
        description="Recompute every submission from its stored points and noise, and "
        "check the SHA-256 chain of the event log. Every problem is printed with the "
        "row's table and id; the exit status is 1 when there is any, 0 otherwise.",
    )
    _add_database_option(p)
    p.set_defaults(run=_run_verify)


@contextmanager
def _study_database(args: argparse.Namespace) -> Iterator[Engine]:
    """An engine on the existing study database of ``--db`` (or TEACHLAB_DATABASE_URL).

    A SQLite file must exist (opening one would create an empty database); a database the
    driver cannot read is one line naming it, without its password.
    """
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import SQLAlchemyError

    from app.db import create_db_engine
    from app.services.integrity import IntegrityError, sqlite_database_path

    url = _database_url(args)
    shown = make_url(url).render_as_string(hide_password=True)
    try:
        if make_url(url).get_backend_name() == "sqlite":
            sqlite_database_path(url)
        engine = create_db_engine(url)
    except IntegrityError as exc:
        raise CommandError(str(exc)) from None
    try:
        yield engine
    except SQLAlchemyError as exc:
        reason = getattr(exc, "orig", None) or exc
        raise CommandError(f"cannot read the study database {shown}: {reason}") from None
    finally:
        engine.dispose()


def _run_verify(args: argparse.Namespace) -> int:
    from sqlalchemy.engine import make_url

    from app.services.integrity import IntegrityError, verify_database

    shown = make_url(_database_url(args)).render_as_string(hide_password=True)
    with _study_database(args) as engine:
        try:
            report = verify_database(engine)
        except IntegrityError as exc:
            raise CommandError(str(exc)) from None
    for finding in report.findings:
        print(finding)
    verdict = "intact" if report.intact else f"{len(report.findings)} problem(s)"
    print(
        f"{shown}: {report.submissions} submissions recomputed, {report.events} events "
        f"checked (chain head {report.chain_head}): {verdict}"
    )
    return 0 if report.intact else 1


# --- export and analyse ---------------------------------------------------------------------


def _add_study_file_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--study",
        type=Path,
        metavar="FILE",
        help="the study design (default: TEACHLAB_STUDY_FILE, else the paper's study)",
    )


def _study_design(args: argparse.Namespace) -> StudyDesign:
    from app.config import get_settings
    from app.design import DesignError, design_from_settings

    try:
        return design_from_settings(args.study or get_settings().study_file)
    except DesignError as exc:
        raise CommandError(str(exc)) from None


def _add_export(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export",
        help="write the study's data: CSV and JSON per table, codebook.md, export.zip",
        description="Write participants, submissions, events and summary as CSV and JSON, "
        "codebook.md (every column, unit and the study's configuration) and export.zip "
        "with all of them: the files the dashboard serves, from one snapshot of the "
        "database, streamed so that a large study fits in memory.",
    )
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="folder for the files")
    p.add_argument(
        "--include-previews",
        action="store_true",
        help="also export the experimenter's previews (marked in participants.preview)",
    )
    _add_database_option(p)
    _add_study_file_option(p)
    p.set_defaults(run=_run_export)


def _run_export(args: argparse.Namespace) -> int:
    from app.services.export import write_export

    design = _study_design(args)
    with _study_database(args) as engine:
        return _write_outputs(
            args.out,
            lambda: write_export(engine, design, args.out, include_previews=args.include_previews),
        )


def _add_analyse(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "analyse",
        help="the paper's analysis of a study: report (Markdown, HTML), figure, JSON",
        description="SPEC section 5 on the live database or on an exported submissions.csv: "
        "per group and phase mean and sd, the comparisons (change later - earlier) with "
        "the 3-sd outlier rule, Student's and Welch's t-tests, Cohen's d, 95% CIs, the "
        "baseline check, and the paper's figure.",
    )
    source = p.add_mutually_exclusive_group()
    source.add_argument("--db", metavar="URL", help="database URL (default: TEACHLAB_DATABASE_URL)")
    source.add_argument(
        "--csv", type=Path, metavar="FILE", help="an exported submissions.csv instead of a database"
    )
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="folder for the report")
    _add_study_file_option(p)
    p.set_defaults(run=_run_analyse)


def _run_analyse(args: argparse.Namespace) -> int:
    from app.analysis import SubmissionsFileError, analyse, plan_from_design, read_submissions_csv
    from app.analysis.report import write_report
    from app.services.dashboard import submission_records
    from app.services.export import read_snapshot

    design = _study_design(args)
    if args.csv is not None:
        try:
            records = read_submissions_csv(args.csv)
        except SubmissionsFileError as exc:
            raise CommandError(str(exc)) from None
    else:
        with _study_database(args) as engine, read_snapshot(engine) as session:
            records = submission_records(session)
    try:
        analysis = analyse(records, plan_from_design(design), design.groups)
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    decade_measures = design.robot_model.decade_measures
    return _write_outputs(args.out, lambda: write_report(analysis, args.out, decade_measures))


# --- pilot and power ------------------------------------------------------------------------


def _share(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a share between 0 and 1, got {text!r}"
        ) from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a share between 0 and 1, got {text}")
    return value


def _probability(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1), got {text!r}") from None
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"expected a number strictly between 0 and 1, got {text}")
    return value


def _effect_size(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an effect size d, got {text!r}") from None
    if not (abs(value) < float("inf") and value != 0.0):
        raise argparse.ArgumentTypeError(f"expected a finite effect size other than 0, got {text}")
    return value


def _day_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not 0.0 < value <= 86400.0:
        raise argparse.ArgumentTypeError(
            f"a day of the pilot must last more than 0 and at most 86400 seconds, got {text}"
        )
    return value


def _teacher_name(text: str) -> str:
    # Imported when the option is parsed, so that `teachlab --help` does not load numpy.
    from app.bots.teachers import TEACHERS

    if text not in TEACHERS:
        raise argparse.ArgumentTypeError(
            f"unknown teacher {text!r}; choose from {', '.join(TEACHERS)}"
        )
    return text


def _add_power_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--alpha", type=_probability, default=0.05, help="significance level")
    p.add_argument("--power", type=_probability, default=0.8, help="power to plan for")


def _add_pilot(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "pilot",
        help="pilot the study with simulated teachers, then analyse what was stored",
        description="Take simulated teachers through the study's HTTP API (in-process on a "
        "fresh temporary database, or against a running server with --url), then write the "
        "analysis report and the sample size each comparison calls for to --out.",
    )
    p.add_argument("--participants", type=_positive_int, default=32, help="number of bots")
    p.add_argument(
        "--teacher",
        type=_teacher_name,
        default="learner",
        help="random, novice, learner or optimal",
    )
    p.add_argument("--retention", type=_share, default=0.3, help="learner: share kept, same skill")
    p.add_argument("--transfer", type=_share, default=0.5, help="learner: share kept, other skill")
    p.add_argument(
        "--max-checks", type=_positive_int, default=30, help="learner: score checks per trial"
    )
    p.add_argument(
        "--seed",
        type=int,
        default=1,
        help="seed of the bots (and, in-process, of the group assignment)",
    )
    p.add_argument(
        "--url",
        help="base URL of a running teachlab server (default: in-process); the analysis "
        "follows this machine's study file (TEACHLAB_STUDY_FILE), which must be the server's",
    )
    p.add_argument(
        "--admin-token",
        help="the server's admin token to read the results back (default: "
        "TEACHLAB_ADMIN_TOKEN); only with --url",
    )
    p.add_argument("--concurrency", type=_positive_int, default=8, help="bots at once")
    p.add_argument(
        "--day-seconds",
        type=_day_seconds,
        default=None,
        help="how long a day of the study's return-visit delays lasts, in seconds (e.g. 0.01: "
        "a week's break takes 0.07 s); in-process only, and only for a study with [[sessions]]",
    )
    p.add_argument("--out", type=Path, default=Path("pilot-out"), help="folder for the report")
    _add_power_options(p)
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(run=_run_pilot)


def _run_pilot(args: argparse.Namespace) -> int:
    import tempfile

    import httpx

    from app.bots.http import PilotError
    from app.bots.pilot import run_pilot
    from app.bots.report import PilotDescription, write_pilot_report
    from app.bots.session import ProtocolError
    from app.bots.teachers import teacher_factory
    from app.config import get_settings
    from app.design import DesignError, design_from_settings

    settings = get_settings()
    try:
        design = design_from_settings(settings.study_file)
    except DesignError as exc:
        raise CommandError(str(exc)) from None
    admin_token = args.admin_token or (
        settings.admin_token.get_secret_value() if settings.admin_token else None
    )
    if args.day_seconds is not None and (args.url or not design.sessions):
        raise CommandError(
            "--day-seconds shortens the return-visit delays of an in-process pilot: "
            + (
                "a server's delays are its own study file's"
                if args.url
                else "this study has no [[sessions]], so there is nothing to shorten"
            )
        )
    if args.url and not admin_token:
        raise CommandError(
            "--url needs the server's admin token: --admin-token or TEACHLAB_ADMIN_TOKEN"
        )
    factory = teacher_factory(
        args.teacher, retention=args.retention, transfer=args.transfer, max_checks=args.max_checks
    )
    from tqdm import tqdm

    bar = tqdm(
        total=args.participants,
        unit="bot",
        desc="pilot",
        file=sys.stderr,
        disable=args.no_progress,
    )

    def progress(done: int) -> None:
        bar.update(done)

    try:
        with tempfile.TemporaryDirectory(prefix="teachlab-pilot-") as work_dir:
            data = run_pilot(
                factory,
                args.participants,
                args.seed,
                url=args.url,
                admin_token=admin_token,
                work_dir=Path(work_dir),
                concurrency=args.concurrency,
                progress=progress,
                day_seconds=args.day_seconds,
            )
    except httpx.HTTPError as exc:
        raise CommandError(f"cannot talk to {args.url or 'the app'}: {exc}") from None
    except (PilotError, ProtocolError) as exc:
        raise CommandError(str(exc)) from None
    finally:
        bar.close()
    learner = args.teacher == "learner"
    description = PilotDescription(
        teacher=args.teacher,
        participants=args.participants,
        seed=args.seed,
        server=args.url or "in-process, fresh temporary SQLite database",
        retention=args.retention if learner else None,
        transfer=args.transfer if learner else None,
        max_checks=args.max_checks if learner else None,
    )
    return _write_outputs(
        args.out,
        lambda: write_pilot_report(
            data, design, description, args.out, alpha=args.alpha, power=args.power
        ),
    )


def _add_power(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "power",
        help="participants per group for a two-tailed two-sample t-test",
        description="Sample size per group for the study's t-test (noncentral t), from an "
        "effect size or from every comparison of a pilot's (or any analysis') report.",
    )
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--effect", type=_effect_size, metavar="D", help="Cohen's d to detect")
    source.add_argument(
        "--from",
        dest="report_dir",
        type=Path,
        metavar="DIR",
        help="a folder with analysis.json (the output of pilot or analyse)",
    )
    _add_power_options(p)
    p.set_defaults(run=_run_power)


def _run_power(args: argparse.Namespace) -> int:
    import json

    from app.bots.power import contrast_powers, power_table_markdown, sample_size

    if args.power <= args.alpha:
        raise CommandError(f"--power ({args.power}) must be larger than --alpha ({args.alpha})")
    if args.effect is not None:
        try:
            result = sample_size(args.effect, args.alpha, args.power)
        except ValueError as exc:
            raise CommandError(str(exc)) from None
        print(
            f"d = {result.effect:g}, alpha {result.alpha:g}, power {result.goal:g}: "
            f"{result.n_per_group} per group ({result.n_total} in total), "
            f"achieved power {result.achieved_power:.3f}"
        )
        return 0
    path = args.report_dir / "analysis.json"
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
        rows = contrast_powers(document, args.alpha, args.power)
    except OSError as exc:
        raise CommandError(f"cannot read {path}: {exc.strerror}") from None
    except ValueError as exc:  # json.JSONDecodeError is a ValueError too
        raise CommandError(f"{path}: {exc}") from None
    print(power_table_markdown(rows, args.alpha, args.power))
    return 0


# --- entry point ---------------------------------------------------------------------------

_COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [
    _add_study,
    _add_migrate,
    _add_serve,
    _add_backup,
    _add_restore,
    _add_verify,
    _add_export,
    _add_analyse,
    _add_pilot,
    _add_power,
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="teachlab",
        description="Run machine-teaching studies of human teachers of robots.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in _COMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except CommandError as exc:
        print(f"teachlab {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"teachlab {args.command}: interrupted", file=sys.stderr)
        return 130
