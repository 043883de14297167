"""submission.robot, .theta, .domain, .target: submissions of any robot (the arm too).

A submission names its robot, keeps Theta~ row by row in ``theta`` (shape (outputs, s):
[[k, d]] for the pendulum, two rows of five for the arm), the domain its points were taken
in (every coordinate's [min, max], which Phibar and the index depend on) and the skill it
taught (``target``: Theta* by rows, start state, duration; a study file may define its own
skills, so the name alone does not say). ``theta_k`` and ``theta_d`` stay the pendulum's
columns and are null for another robot. Existing rows are the paper's pendulum: robot =
'pendulum', theta = [[theta_k, theta_d]], the box q in [-pi, pi], qd in [-v_max, v_max]
and the built-in S1 or S2 they taught; nothing else changes.

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-16 06:00:00
"""

import math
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
    sa.column("v_max", sa.Float()),
    sa.column("theta", sa.JSON()),
    sa.column("domain", sa.JSON()),
    sa.column("skill", sa.String()),
    sa.column("target", sa.JSON()),
)

# The built-in skills a submission could teach before this revision (the pendulum's), as
# app.teaching.skills defines them; written out so the migration never changes with the code.
_GRAVITY = 9.81
_PENDULUM_SKILLS = {
    "S1": [[_GRAVITY, 0.0]],
    "S2": [[_GRAVITY, 2.0 * math.sqrt(_GRAVITY)]],
}


def _target(skill: str) -> dict[str, object]:
    return {"theta_star": _PENDULUM_SKILLS[skill], "x0": [math.pi / 2, 0.0], "duration": 3.0}


def upgrade() -> None:
    with op.batch_alter_table("submission") as batch:
        batch.add_column(
            sa.Column("robot", sa.String(length=32), server_default="pendulum", nullable=False)
        )
        batch.add_column(sa.Column("theta", sa.JSON(), nullable=True))
        batch.add_column(sa.Column("domain", sa.JSON(), nullable=True))
        batch.add_column(sa.Column("target", sa.JSON(), nullable=True))
    connection = op.get_bind()
    rows = connection.execute(
        sa.select(
            _submission.c.id,
            _submission.c.theta_k,
            _submission.c.theta_d,
            _submission.c.v_max,
            _submission.c.skill,
        )
    ).all()
    for row_id, theta_k, theta_d, v_max, skill in rows:
        connection.execute(
            _submission.update()
            .where(_submission.c.id == row_id)
            .values(
                theta=[[theta_k, theta_d]],
                domain={"q": [-math.pi, math.pi], "qd": [-v_max, v_max]},
                target=_target(skill),
            )
        )
    with op.batch_alter_table("submission") as batch:
        batch.alter_column("theta", existing_type=sa.JSON(), nullable=False)
        batch.alter_column("domain", existing_type=sa.JSON(), nullable=False)
        batch.alter_column("target", existing_type=sa.JSON(), nullable=False)
        batch.alter_column("theta_k", existing_type=sa.Float(), nullable=True)
        batch.alter_column("theta_d", existing_type=sa.Float(), nullable=True)


def downgrade() -> None:
    # Only the pendulum's rows fit the older schema.
    connection = op.get_bind()
    connection.execute(sa.text("DELETE FROM submission WHERE robot != 'pendulum'"))
    with op.batch_alter_table("submission") as batch:
        batch.alter_column("theta_d", existing_type=sa.Float(), nullable=False)
        batch.alter_column("theta_k", existing_type=sa.Float(), nullable=False)
        batch.drop_column("target")
        batch.drop_column("domain")
        batch.drop_column("theta")
        batch.drop_column("robot")
