"""sessions of both legs: the coach's symmetry threshold (|limb symmetry index| above it flags a
stride metric; null: the default 10 %)

Revision ID: 0007_bilat_svc
Revises: 0005_video
"""
import sqlalchemy as sa
from alembic import op

revision = '0007_bilat_svc'
down_revision = '0005_video'
branch_labels = None
depends_on = None

_NEVER_REUSE = {'sqlite_autoincrement': True}


def upgrade() -> None:
    with op.batch_alter_table('sessions', schema=None, table_kwargs=_NEVER_REUSE) as batch_op:
        batch_op.add_column(sa.Column('symmetry_threshold_pct', sa.Float(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table('sessions', schema=None, table_kwargs=_NEVER_REUSE) as batch_op:
        batch_op.drop_column('symmetry_threshold_pct')
