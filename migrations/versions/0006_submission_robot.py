"""submission.robot and submission.theta: submissions of any robot (the arm beside the pendulum).

A submission names its robot and keeps Theta~ row by row in ``theta`` (shape (outputs, s):
[[k, d]] for the pendulum, two rows of five for the arm); ``theta_k`` and ``theta_d`` stay
the pendulum's columns and are null for another robot. Existing rows are the pendulum's:
they get robot = 'pendulum' and theta = [[theta_k, theta_d]], nothing else changes.

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-16 06:00:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_submission = sa.table(
    "submission",
    sa.column("id", sa.Integer()),
    sa.column("theta_k", sa.Float()),
    sa.column("theta_d", sa.Float()),
    sa.column("theta", sa.JSON()),
)


def upgrade() -> None:
    with op.batch_alter_table("submission") as batch:
        batch.add_column(
            sa.Column("robot", sa.String(length=32), server_default="pendulum", nullable=False)
        )
        batch.add_column(sa.Column("theta", sa.JSON(), nullable=True))
    connection = op.get_bind()
    rows = connection.execute(
        sa.select(_submission.c.id, _submission.c.theta_k, _submission.c.theta_d)
    ).all()
    for row_id, theta_k, theta_d in rows:
        connection.execute(
            _submission.update()
            .where(_submission.c.id == row_id)
            .values(theta=[[theta_k, theta_d]])
        )
    with op.batch_alter_table("submission") as batch:
        batch.alter_column("theta", existing_type=sa.JSON(), nullable=False)
        batch.alter_column("theta_k", existing_type=sa.Float(), nullable=True)
        batch.alter_column("theta_d", existing_type=sa.Float(), nullable=True)


def downgrade() -> None:
    # Only the pendulum's rows fit the older schema.
    connection = op.get_bind()
    connection.execute(sa.text("DELETE FROM submission WHERE robot != 'pendulum'"))
    with op.batch_alter_table("submission") as batch:
        batch.alter_column("theta_d", existing_type=sa.Float(), nullable=False)
        batch.alter_column("theta_k", existing_type=sa.Float(), nullable=False)
        batch.drop_column("theta")
        batch.drop_column("robot")
