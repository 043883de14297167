"""Initial tables: participant, assignment_slot, submission, draft and the event chain.

Revision ID: 0001
Revises:
Create Date: 2026-12-13 18:36:32.022470
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

import app.db

revision: str = '0001'
down_revision: str | None = None
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table('participant',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('token_hash', sa.String(length=64), nullable=False),
    sa.Column('external_id', sa.String(length=128), nullable=True),
    sa.Column('recruiter_params', sa.JSON(), nullable=False),
    sa.Column('group', sa.String(length=32), nullable=False),
    sa.Column('assigned_at', app.db.UTCDateTime(timezone=True), nullable=False),
    sa.Column('noise_seed', sa.BigInteger(), nullable=False),
    sa.Column('current_phase', sa.Integer(), nullable=False),
    sa.Column('created_at', app.db.UTCDateTime(timezone=True), nullable=False),
    sa.Column('consented_at', app.db.UTCDateTime(timezone=True), nullable=False),
    sa.Column('last_seen_at', app.db.UTCDateTime(timezone=True), nullable=False),
    sa.Column('completed_at', app.db.UTCDateTime(timezone=True), nullable=True),
    sa.Column('completion_code', sa.String(length=32), nullable=True),
    sa.CheckConstraint('current_phase >= 1', name=op.f('ck_participant_current_phase_positive')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_participant')),
    sa.UniqueConstraint('external_id', name=op.f('uq_participant_external_id')),
    sa.UniqueConstraint('token_hash', name=op.f('uq_participant_token_hash'))
    )
    op.create_table('assignment_slot',
    sa.Column('slot', sa.Integer(), autoincrement=False, nullable=False),
    sa.Column('block', sa.Integer(), nullable=False),
    sa.Column('group', sa.String(length=32), nullable=False),
    sa.Column('participant_id', sa.Integer(), nullable=True),
    sa.Column('assigned_at', app.db.UTCDateTime(timezone=True), nullable=False),
    sa.Column('released_at', app.db.UTCDateTime(timezone=True), nullable=True),
    sa.ForeignKeyConstraint(['participant_id'], ['participant.id'], name=op.f('fk_assignment_slot_participant_id_participant'), ondelete='SET NULL'),
    sa.PrimaryKeyConstraint('slot', name=op.f('pk_assignment_slot')),
    sa.UniqueConstraint('participant_id', name=op.f('uq_assignment_slot_participant_id'))
    )
    op.create_table('draft',
    sa.Column('participant_id', sa.Integer(), nullable=False),
    sa.Column('phase', sa.Integer(), nullable=False),
    sa.Column('points', sa.JSON(), nullable=False),
    sa.Column('updated_at', app.db.UTCDateTime(timezone=True), nullable=False),
    sa.ForeignKeyConstraint(['participant_id'], ['participant.id'], name=op.f('fk_draft_participant_id_participant'), ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('participant_id', name=op.f('pk_draft'))
    )
    op.create_table('event',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('participant_id', sa.Integer(), nullable=True),
    sa.Column('kind', sa.String(length=32), nullable=False),
    sa.Column('phase', sa.Integer(), nullable=True),
    sa.Column('payload', sa.JSON(), nullable=True),
    sa.Column('created_at', app.db.UTCDateTime(timezone=True), nullable=False),
    sa.Column('prev_hash', sa.String(length=64), nullable=False),
    sa.Column('hash', sa.String(length=64), nullable=False),
    sa.ForeignKeyConstraint(['participant_id'], ['participant.id'], name=op.f('fk_event_participant_id_participant'), ondelete='RESTRICT'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_event')),
    sa.UniqueConstraint('hash', name=op.f('uq_event_hash'))
    )
    with op.batch_alter_table('event', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_event_kind'), ['kind'], unique=False)
        batch_op.create_index(batch_op.f('ix_event_participant_id'), ['participant_id'], unique=False)

    op.create_table('submission',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('participant_id', sa.Integer(), nullable=False),
    sa.Column('phase', sa.Integer(), nullable=False),
    sa.Column('skill', sa.String(length=64), nullable=False),
    sa.Column('guided', sa.Boolean(), nullable=False),
    sa.Column('points', sa.JSON(), nullable=False),
    sa.Column('noise', sa.JSON(), nullable=False),
    sa.Column('sigma', sa.Float(), nullable=False),
    sa.Column('v_max', sa.Float(), nullable=False),
    sa.Column('lam', sa.Float(), nullable=False),
    sa.Column('phi', sa.JSON(), nullable=False),
    sa.Column('phibar', sa.JSON(), nullable=False),
    sa.Column('abs_det_phibar', sa.Float(), nullable=False),
    sa.Column('score', sa.Float(), nullable=False),
    sa.Column('theta_k', sa.Float(), nullable=False),
    sa.Column('theta_d', sa.Float(), nullable=False),
    sa.Column('e_rmse', sa.Float(), nullable=False),
    sa.Column('e_l2', sa.Float(), nullable=False),
    sa.Column('diverged', sa.Boolean(), nullable=False),
    sa.Column('shown_at', app.db.UTCDateTime(timezone=True), nullable=True),
    sa.Column('first_move_at', app.db.UTCDateTime(timezone=True), nullable=True),
    sa.Column('submitted_at', app.db.UTCDateTime(timezone=True), nullable=False),
    sa.Column('seconds_from_display', sa.Float(), nullable=True),
    sa.Column('seconds_from_first_move', sa.Float(), nullable=True),
    sa.ForeignKeyConstraint(['participant_id'], ['participant.id'], name=op.f('fk_submission_participant_id_participant'), ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_submission')),
    sa.UniqueConstraint('participant_id', 'phase', name=op.f('uq_submission_participant_id_phase'))
    )
    with op.batch_alter_table('submission', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_submission_participant_id'), ['participant_id'], unique=False)



def downgrade() -> None:
    with op.batch_alter_table('submission', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_submission_participant_id'))

    op.drop_table('submission')
    with op.batch_alter_table('event', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_event_participant_id'))
        batch_op.drop_index(batch_op.f('ix_event_kind'))

    op.drop_table('event')
    op.drop_table('draft')
    op.drop_table('assignment_slot')
    op.drop_table('participant')
