"""accounts: clubs, users, tokens, the audit log; every athlete in a club; ids never reused

Athletes stored before accounts existed are put in one club, "Club", which the first admin's
set-up takes over. On SQLite the tables are rebuilt with AUTOINCREMENT: without it the id of a
deleted newest row is handed out again, and an audit event or a late job of the deleted athlete,
session or recording would name the new one.

Revision ID: 0003
Revises: 0002
"""
import datetime as dt

import sqlalchemy as sa
from alembic import op

revision = '0003'
down_revision = '0002'
branch_labels = None
depends_on = None


_ID_TABLES = ('athletes', 'sessions', 'recordings', 'stored_files', 'method_results')
_NEVER_REUSE = {'sqlite_autoincrement': True}


def _recreate() -> str:
    return 'always' if op.get_bind().dialect.name == 'sqlite' else 'auto'


def upgrade() -> None:
    op.create_table('clubs',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('name', sa.String(length=200), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.PrimaryKeyConstraint('id'),
    sa.UniqueConstraint('name'),
    **_NEVER_REUSE
    )
    op.create_table('users',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('club_id', sa.Integer(), nullable=False),
    sa.Column('username', sa.String(length=100), nullable=False),
    sa.Column('password_hash', sa.String(length=255), nullable=False),
    sa.Column('role', sa.String(length=20), nullable=False),
    sa.Column('athlete_id', sa.Integer(), nullable=True),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('password_changed_at', sa.DateTime(timezone=True), nullable=False),
    sa.ForeignKeyConstraint(['athlete_id'], ['athletes.id'], ondelete='SET NULL'),
    sa.ForeignKeyConstraint(['club_id'], ['clubs.id'], ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id'),
    sa.UniqueConstraint('username'),
    **_NEVER_REUSE
    )
    with op.batch_alter_table('users', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_users_club_id'), ['club_id'], unique=False)
    op.create_table('tokens',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('kind', sa.String(length=20), nullable=False),
    sa.Column('token_sha256', sa.String(length=64), nullable=False),
    sa.Column('user_id', sa.Integer(), nullable=True),
    sa.Column('session_id', sa.Integer(), nullable=True),
    sa.Column('label', sa.String(length=200), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('expires_at', sa.DateTime(timezone=True), nullable=True),
    sa.Column('revoked_at', sa.DateTime(timezone=True), nullable=True),
    sa.Column('last_used_at', sa.DateTime(timezone=True), nullable=True),
    sa.Column('address', sa.String(length=100), nullable=False),
    sa.ForeignKeyConstraint(['session_id'], ['sessions.id'], ondelete='CASCADE'),
    sa.ForeignKeyConstraint(['user_id'], ['users.id'], ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id'),
    sa.UniqueConstraint('token_sha256'),
    **_NEVER_REUSE
    )
    with op.batch_alter_table('tokens', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_tokens_kind'), ['kind'], unique=False)
        batch_op.create_index(batch_op.f('ix_tokens_session_id'), ['session_id'], unique=False)
        batch_op.create_index(batch_op.f('ix_tokens_user_id'), ['user_id'], unique=False)
    op.create_table('audit_events',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('club_id', sa.Integer(), nullable=True),
    sa.Column('user_id', sa.Integer(), nullable=True),
    sa.Column('username', sa.String(length=100), nullable=False),
    sa.Column('action', sa.String(length=20), nullable=False),
    sa.Column('athlete_id', sa.Integer(), nullable=True),
    sa.Column('target', sa.String(length=200), nullable=False),
    sa.Column('address', sa.String(length=100), nullable=False),
    sa.Column('detail', sa.JSON(), nullable=False),
    sa.PrimaryKeyConstraint('id'),
    **_NEVER_REUSE
    )
    with op.batch_alter_table('audit_events', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_audit_events_at'), ['at'], unique=False)
        batch_op.create_index(batch_op.f('ix_audit_events_athlete_id'), ['athlete_id'], unique=False)
        batch_op.create_index(batch_op.f('ix_audit_events_club_id'), ['club_id'], unique=False)

    # Athletes from before accounts: into one club, which the first admin's set-up takes over.
    bind = op.get_bind()
    n_athletes = bind.execute(sa.text("SELECT COUNT(*) FROM athletes")).scalar() or 0
    with op.batch_alter_table('athletes', schema=None) as batch_op:
        batch_op.add_column(sa.Column('club_id', sa.Integer(), nullable=True))
    if n_athletes:
        clubs = sa.table('clubs', sa.column('id', sa.Integer), sa.column('name', sa.String),
                         sa.column('created_at', sa.DateTime(timezone=True)))
        op.bulk_insert(clubs, [{'id': 1, 'name': 'Club', 'created_at': dt.datetime.now(dt.timezone.utc)}])
        bind.execute(sa.text("UPDATE athletes SET club_id = 1"))
        if bind.dialect.name == 'postgresql':  # the explicit id 1 must not be handed out again
            bind.execute(sa.text("SELECT setval(pg_get_serial_sequence('clubs', 'id'), 1)"))
    with op.batch_alter_table('athletes', recreate=_recreate(), table_kwargs=_NEVER_REUSE) as batch_op:
        batch_op.alter_column('club_id', existing_type=sa.Integer(), nullable=False)
        batch_op.create_index(batch_op.f('ix_athletes_club_id'), ['club_id'], unique=False)
        batch_op.create_foreign_key('fk_athletes_club_id_clubs', 'clubs', ['club_id'], ['id'], ondelete='CASCADE')
    for table in _ID_TABLES[1:]:
        with op.batch_alter_table(table, recreate=_recreate(), table_kwargs=_NEVER_REUSE):
            pass


def downgrade() -> None:
    with op.batch_alter_table('athletes', schema=None) as batch_op:
        batch_op.drop_constraint('fk_athletes_club_id_clubs', type_='foreignkey')
        batch_op.drop_index(batch_op.f('ix_athletes_club_id'))
        batch_op.drop_column('club_id')
    op.drop_table('audit_events')
    op.drop_table('tokens')
    op.drop_table('users')
    op.drop_table('clubs')
