"""Settings from environment variables with the prefix ``TEACHLAB_``.

Every setting has a safe default so that ``teachlab serve`` works on a fresh machine:
an embedded SQLite file in the working directory, a generated admin token and the
paper's own study design.
"""

from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field, SecretStr
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="TEACHLAB_", extra="ignore")

    database_url: str = Field(
        default="sqlite:///./teachlab.db",
        description="SQLAlchemy URL; SQLite by default, postgresql+psycopg://... to scale out.",
    )
    admin_token: SecretStr | None = Field(
        default=None,
        description="Experimenter token; when unset one is generated at first start and "
        "stored beside the database.",
    )
    study_file: Path | None = Field(
        default=None, description="TOML study design; unset means the paper's study."
    )
    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=1, le=65535)
    public_url: str | None = Field(
        default=None, description="Base URL participants reach, used in the study link."
    )
    assignment_seed: int = Field(
        default=20210421, description="Seed of the permuted-block randomisation."
    )
    max_body_bytes: int = Field(default=64 * 1024, ge=1024)
    score_checks_per_minute: int = Field(
        default=120,
        ge=1,
        description="Score checks a participant may make a minute (per address and token); "
        "a guided trial takes about ten.",
    )
    sign_in_attempts_per_minute: int = Field(
        default=10, ge=1, description="Experimenter sign-in attempts a client address may make."
    )
    enrolments_per_minute: int = Field(
        default=120,
        ge=1,
        description="New participants a client address may enrol a minute; generous, since "
        "a lab room or a campus reaches the server from one address.",
    )
    events_per_minute: int = Field(
        default=360,
        ge=1,
        description="Events and saved drafts a participant may send a minute (per address "
        "and token); the trial page sends at most one draft per 0.4 s pause of the sliders.",
    )
    max_event_detail_bytes: int = Field(
        default=4096,
        ge=256,
        description="Largest detail of a client event, as compact JSON (UTF-8 bytes).",
    )
    participant_requests_at_once: int | None = Field(
        default=None,
        ge=1,
        description="Participant API requests let into the app at a time, the others waiting "
        "in the order of what participants wait for (app.request_order); unset: 1 on SQLite, "
        "8 on PostgreSQL.",
    )
    sqlite_busy_timeout_seconds: float = Field(
        default=30.0,
        gt=0,
        le=3600,
        description="How long a SQLite write waits for a lock another process holds before "
        "the request is answered 503.",
    )
    sqlite_synchronous: Literal["FULL", "NORMAL"] = Field(
        default="FULL",
        description="FULL: an enrolment, a submission or a questionnaire's answers are on the "
        "disk before they are acknowledged (the other writes commit without an fsync of their "
        "own). NORMAL may lose the last acknowledged submissions on a power cut; it is there "
        "to measure the cost.",
    )
    log_level: str = "info"


@lru_cache
def get_settings() -> Settings:
    return Settings()
