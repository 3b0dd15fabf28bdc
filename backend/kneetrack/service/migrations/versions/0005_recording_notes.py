"""recording notes: a coach's free text on one recording (editable with PATCH, like the athlete's
and the session's notes)

Revision ID: 0005_recording_notes
Revises: 0004
"""
import sqlalchemy as sa
from alembic import op

revision = '0005_recording_notes'
down_revision = '0004'
branch_labels = None
depends_on = None

_NEVER_REUSE = {'sqlite_autoincrement': True}


def upgrade() -> None:
    with op.batch_alter_table('recordings', schema=None, table_kwargs=_NEVER_REUSE) as batch_op:
        batch_op.add_column(sa.Column('notes', sa.Text(), nullable=False, server_default=''))


def downgrade() -> None:
    with op.batch_alter_table('recordings', schema=None, table_kwargs=_NEVER_REUSE) as batch_op:
        batch_op.drop_column('notes')
