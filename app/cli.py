"""The ``teachlab`` command line.

Each sub-command imports what it needs only when it runs, so ``teachlab study`` does not
load the web stack and ``teachlab --help`` answers at once. A mistyped option or value is
reported by argparse with exit status 2; a failure the user can fix (a missing file, a bad
study design) is reported as one line on stderr with exit status 1, never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path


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


# --- study -------------------------------------------------------------------------------


def _add_study(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "study",
        help="reproduce the paper's simulation study (tables, CSV, figure)",
        description="Reproduce the figure 'Error in behaviour reproduced by the learner and "
        "learnt model': E_RMSE and E_l2 against the angle w between the feature vectors.",
    )
    p.add_argument("--trials", type=_positive_int, default=500, help="trials per (skill, sigma, w)")
    p.add_argument("--seed", type=int, default=0, help="seed of the noise draws")
    p.add_argument("--skills", nargs="+", default=["S1", "S2"], metavar="SKILL")
    p.add_argument(
        "--sigmas", nargs="+", type=_non_negative_float, default=[0.05, 0.1, 0.15], metavar="SIGMA"
    )
    p.add_argument("--out", type=Path, default=Path("study-out"), help="folder for the files")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(run=_run_study)


def _run_study(args: argparse.Namespace) -> int:
    from app.teaching.skills import get_skill
    from app.teaching.study import StudyConfig, run_study, write_study_outputs

    try:
        skills = [get_skill(name) for name in args.skills]
    except KeyError as exc:
        raise CommandError(str(exc.args[0])) from None
    config = StudyConfig(
        skills=tuple(skills), sigmas=tuple(args.sigmas), trials=args.trials, seed=args.seed
    )
    progress = None
    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=config.n_rollouts, unit="rollout", desc="study", file=sys.stderr)

        def progress(done: int) -> None:
            bar.update(done)

    try:
        result = run_study(config, progress=progress)
    finally:
        if bar is not None:
            bar.close()
    try:
        written = write_study_outputs(result, args.out)
    except OSError as exc:
        raise CommandError(f"cannot write to {args.out}: {exc.strerror}") from None
    for path in written:
        print(path)
    return 0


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


def _add_serve(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "serve",
        help="run the study server (migrates the database first)",
        description="Migrate the database to the latest schema, then serve the participant "
        "pages, the API and the experimenter's dashboard with uvicorn.",
    )
    p.add_argument("--host", help="address to listen on (default: TEACHLAB_HOST, 127.0.0.1)")
    p.add_argument("--port", type=_port, help="port (default: TEACHLAB_PORT, 8000)")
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
    uvicorn.run(
        app,
        host=args.host or settings.host,
        port=args.port or settings.port,
        log_level=settings.log_level,
    )
    return 0


# --- entry point ---------------------------------------------------------------------------

_COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [
    _add_study,
    _add_migrate,
    _add_serve,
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
