"""participant.is_preview: the experimenter's "preview as <group>" walks through the study.

Every participant before this revision is a real one (false).

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-16 05:50:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # Never recreated: SQLite adds a column in place, and rebuilding participant would
    # cascade-delete every row that refers to it (its foreign keys are on).
    with op.batch_alter_table("participant", schema=None, recreate="never") as batch_op:
        batch_op.add_column(
            sa.Column("is_preview", sa.Boolean(), server_default=sa.false(), nullable=False)
        )


def downgrade() -> None:
    with op.batch_alter_table("participant", schema=None, recreate="never") as batch_op:
        batch_op.drop_column("is_preview")
