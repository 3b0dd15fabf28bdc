"""job attempts: how many times a recording's (or a method comparison's) current generation was
claimed, so that a job whose worker keeps dying (kill -9, out of memory) ends failed after
Settings.job_max_attempts tries instead of being picked up for ever

Revision ID: 0004
Revises: 0003
"""
import sqlalchemy as sa
from alembic import op

revision = '0004'
down_revision = '0003'
branch_labels = None
depends_on = None


_TABLES = ('recordings', 'method_results')
_NEVER_REUSE = {'sqlite_autoincrement': True}


def upgrade() -> None:
    for table in _TABLES:
        with op.batch_alter_table(table, schema=None, table_kwargs=_NEVER_REUSE) as batch_op:
            batch_op.add_column(sa.Column('job_attempts', sa.Integer(), nullable=False, server_default='0'))


def downgrade() -> None:
    for table in _TABLES:
        with op.batch_alter_table(table, schema=None, table_kwargs=_NEVER_REUSE) as batch_op:
            batch_op.drop_column('job_attempts')
