"""method results: a recording's angle by another method, computed as a queued job

Revision ID: 0002
Revises: 0001
"""
import sqlalchemy as sa
from alembic import op

revision = '0002'
down_revision = '0001'
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table('method_results',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('recording_id', sa.Integer(), nullable=False),
    sa.Column('method', sa.String(length=20), nullable=False),
    sa.Column('job_generation', sa.Integer(), nullable=False),
    sa.Column('status', sa.String(length=20), nullable=False),
    sa.Column('progress_pct', sa.Float(), nullable=False),
    sa.Column('error', sa.Text(), nullable=True),
    sa.Column('updated_at', sa.DateTime(timezone=True), nullable=False),
    sa.ForeignKeyConstraint(['recording_id'], ['recordings.id'], ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id'),
    sa.UniqueConstraint('recording_id', 'method')
    )
    with op.batch_alter_table('method_results', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_method_results_recording_id'), ['recording_id'], unique=False)
        batch_op.create_index(batch_op.f('ix_method_results_status'), ['status'], unique=False)


def downgrade() -> None:
    with op.batch_alter_table('method_results', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_method_results_status'))
        batch_op.drop_index(batch_op.f('ix_method_results_recording_id'))
    op.drop_table('method_results')
