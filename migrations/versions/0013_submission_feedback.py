"""submission.feedback: every kind of feedback the trial gave (score, optimal_action, replay).

Revision ID: 0013
Revises: 0012
Create Date: 2026-12-21 20:00:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0013"
down_revision: str | None = "0012"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # Nullable: what an earlier trial gave is the study file's to say, which a migration
    # cannot read (the export falls back to it for these rows). SQLite adds it in place.
    with op.batch_alter_table("submission", schema=None, recreate="never") as batch_op:
        batch_op.add_column(sa.Column("feedback", sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("submission", schema=None, recreate="never") as batch_op:
        batch_op.drop_column("feedback")
