"""The index of a robot with s != 2 features becomes the D-efficiency (SPEC section 6).

An arm submission stored its score as 100 sqrt(det G) / sqrt(det G*), at most 100; the
index is now 100 (det G / det G*)^(1/s). Both are functions of the same ratio r =
sqrt(det G / det G*), so the stored score converts exactly, without the machine teacher's
search: 100 min(r, 1) becomes 100 min(r, 1)^(2/s). The pendulum (s = 2) and every other
column are unchanged, so ``teachlab verify`` recomputes the converted rows. The score_check
events keep the scores the participants were shown (the log is append-only).

Revision ID: 0012
Revises: 0011
Create Date: 2026-12-21 20:00:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0012"
down_revision: str | None = "0011"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_SUBMISSION = sa.table(
    "submission",
    sa.column("id", sa.Integer()),
    sa.column("robot", sa.String()),
    sa.column("phibar", sa.JSON()),
    sa.column("score", sa.Float()),
)


def _rescale(upgrade: bool) -> None:
    """score := 100 (score / 100)^e for every scored row of s != 2 features, e = 2/s up and
    s/2 down (s is the number of rows of its stored Phibar, s x N)."""
    connection = op.get_bind()
    rows = connection.execute(
        sa.select(_SUBMISSION.c.id, _SUBMISSION.c.phibar, _SUBMISSION.c.score).where(
            _SUBMISSION.c.robot != "pendulum", _SUBMISSION.c.score.is_not(None)
        )
    ).all()
    for row_id, phibar, score in rows:
        s = len(phibar)
        if s == 2:
            continue
        exponent = 2.0 / s if upgrade else s / 2.0
        connection.execute(
            _SUBMISSION.update()
            .where(_SUBMISSION.c.id == row_id)
            .values(score=100.0 * (score / 100.0) ** exponent)
        )


def upgrade() -> None:
    _rescale(upgrade=True)


def downgrade() -> None:
    # The inverse map: the earlier revisions' score 100 sqrt(det G) / sqrt(det G*).
    _rescale(upgrade=False)
