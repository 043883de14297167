"""Action demonstrations: what a submission of actions stores, the drafts of actions and
the optimal actions revealed.

Revision ID: 0011
Revises: 0010
Create Date: 2026-12-16 10:00:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

import app.db

revision: str = "0011"
down_revision: str | None = "0010"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # Every submission so far was of chosen states, with its noise and its score. Nothing
    # refers to submission, which is rebuilt (SQLite) to make noise and score nullable.
    with op.batch_alter_table("submission", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column(
                "demonstration", sa.String(length=16), server_default="states", nullable=False
            )
        )
        batch_op.add_column(sa.Column("actions", sa.JSON(), nullable=True))
        batch_op.add_column(sa.Column("action_bound", sa.Float(), nullable=True))
        batch_op.add_column(sa.Column("optimal_actions", sa.JSON(), nullable=True))
        batch_op.add_column(sa.Column("action_error", sa.Float(), nullable=True))
        batch_op.alter_column("noise", existing_type=sa.JSON(), nullable=True)
        batch_op.alter_column("score", existing_type=sa.Float(), nullable=True)
    with op.batch_alter_table("draft", schema=None, recreate="never") as batch_op:
        batch_op.add_column(sa.Column("actions", sa.JSON(), nullable=True))
    op.create_table(
        "optimal_action_reveal",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("phase", sa.Integer(), nullable=False),
        sa.Column("session", sa.Integer(), server_default="1", nullable=False),
        sa.Column("trial", sa.Integer(), nullable=False),
        sa.Column("index", sa.Integer(), nullable=False),
        sa.Column("action", sa.JSON(), nullable=False),
        sa.Column("optimal", sa.JSON(), nullable=False),
        sa.Column("revealed_at", app.db.UTCDateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["participant_id"],
            ["participant.id"],
            name=op.f("fk_optimal_action_reveal_participant_id_participant"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_optimal_action_reveal")),
        sa.UniqueConstraint(
            "participant_id",
            "phase",
            "trial",
            "index",
            name=op.f("uq_optimal_action_reveal_participant_id_phase_trial_index"),
        ),
    )
    with op.batch_alter_table("optimal_action_reveal", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_optimal_action_reveal_participant_id"), ["participant_id"], unique=False
        )


def downgrade() -> None:
    # A database with actions submissions cannot go back: their null noise and score would
    # violate the old NOT NULL, and the downgrade fails.
    with op.batch_alter_table("optimal_action_reveal", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_optimal_action_reveal_participant_id"))
    op.drop_table("optimal_action_reveal")
    with op.batch_alter_table("draft", schema=None, recreate="never") as batch_op:
        batch_op.drop_column("actions")
    with op.batch_alter_table("submission", schema=None) as batch_op:
        batch_op.alter_column("score", existing_type=sa.Float(), nullable=False)
        batch_op.alter_column("noise", existing_type=sa.JSON(), nullable=False)
        batch_op.drop_column("action_error")
        batch_op.drop_column("optimal_actions")
        batch_op.drop_column("action_bound")
        batch_op.drop_column("actions")
        batch_op.drop_column("demonstration")
