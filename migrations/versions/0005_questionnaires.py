"""questionnaire_response, questionnaire_draft: the answers to the study's questionnaires.

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-16 03:10:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

import app.db

revision: str = "0005"
down_revision: str | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def _answers_table(name: str, time_column: str) -> None:
    op.create_table(
        name,
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("questionnaire", sa.String(length=48), nullable=False),
        sa.Column("answers", sa.JSON(), nullable=False),
        sa.Column(time_column, app.db.UTCDateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["participant_id"],
            ["participant.id"],
            name=op.f(f"fk_{name}_participant_id_participant"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("participant_id", "questionnaire", name=op.f(f"pk_{name}")),
    )


def upgrade() -> None:
    _answers_table("questionnaire_response", "submitted_at")
    _answers_table("questionnaire_draft", "updated_at")


def downgrade() -> None:
    op.drop_table("questionnaire_draft")
    op.drop_table("questionnaire_response")
