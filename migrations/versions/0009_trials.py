"""participant.current_trial, submission.trial, draft.trial: phases of several trials.

Revision ID: 0009
Revises: 0008
Create Date: 2026-12-16 09:00:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0009"
down_revision: str | None = "0008"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # Every phase so far had one trial: each participant is on trial 1 of their phase, and
    # every submission and draft was of trial 1.
    # Never recreated: SQLite adds a column in place, and rebuilding participant would
    # cascade-delete every row that refers to it (its foreign keys are on). Nothing refers to
    # submission, which is rebuilt for its new unique constraint.
    with op.batch_alter_table("participant", schema=None, recreate="never") as batch_op:
        batch_op.add_column(
            sa.Column("current_trial", sa.Integer(), server_default="1", nullable=False)
        )
    with op.batch_alter_table("submission", schema=None) as batch_op:
        batch_op.add_column(sa.Column("trial", sa.Integer(), server_default="1", nullable=False))
        batch_op.drop_constraint(op.f("uq_submission_participant_id_phase"), type_="unique")
        batch_op.create_unique_constraint(
            op.f("uq_submission_participant_id_phase_trial"), ["participant_id", "phase", "trial"]
        )
    with op.batch_alter_table("draft", schema=None, recreate="never") as batch_op:
        batch_op.add_column(sa.Column("trial", sa.Integer(), server_default="1", nullable=False))


def downgrade() -> None:
    # A database with submissions of trial 2 or later cannot go back: the old unique
    # constraint (one submission per phase) would be violated, and the downgrade fails.
    with op.batch_alter_table("draft", schema=None, recreate="never") as batch_op:
        batch_op.drop_column("trial")
    with op.batch_alter_table("submission", schema=None) as batch_op:
        batch_op.drop_constraint(op.f("uq_submission_participant_id_phase_trial"), type_="unique")
        batch_op.create_unique_constraint(
            op.f("uq_submission_participant_id_phase"), ["participant_id", "phase"]
        )
        batch_op.drop_column("trial")
    with op.batch_alter_table("participant", schema=None, recreate="never") as batch_op:
        batch_op.drop_column("current_trial")
