"""participant.enrolment_key_hash: a repeated consent request finds its participant again.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-15 21:35:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("participant", schema=None) as batch_op:
        batch_op.add_column(sa.Column("enrolment_key_hash", sa.String(length=64), nullable=True))
        batch_op.create_unique_constraint(
            batch_op.f("uq_participant_enrolment_key_hash"), ["enrolment_key_hash"]
        )


def downgrade() -> None:
    with op.batch_alter_table("participant", schema=None) as batch_op:
        batch_op.drop_constraint(batch_op.f("uq_participant_enrolment_key_hash"), type_="unique")
        batch_op.drop_column("enrolment_key_hash")
