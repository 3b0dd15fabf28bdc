"""videos: a recording's videos (the file as received, its frame rate, its offset to the sensors'
clock, who uploaded it), deleted with the recording

Revision ID: 0005_video
Revises: 0005_recording_notes
"""
import sqlalchemy as sa
from alembic import op

revision = '0005_video'
down_revision = '0005_recording_notes'
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        'videos',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('recording_id', sa.Integer(), nullable=False),
        sa.Column('name', sa.String(length=255), nullable=False),
        sa.Column('rel_path', sa.String(length=500), nullable=False),
        sa.Column('size_bytes', sa.BigInteger(), nullable=False),
        sa.Column('sha256', sa.String(length=64), nullable=False),
        sa.Column('container', sa.String(length=10), nullable=False),
        sa.Column('media_type', sa.String(length=40), nullable=False),
        sa.Column('frame_rate_hz', sa.Float(), nullable=True),
        sa.Column('duration_s', sa.Float(), nullable=True),
        sa.Column('width_px', sa.Integer(), nullable=True),
        sa.Column('height_px', sa.Integer(), nullable=True),
        sa.Column('offset_s', sa.Float(), nullable=False),
        sa.Column('synced_at', sa.DateTime(timezone=True), nullable=True),
        sa.Column('uploaded_by_id', sa.Integer(), nullable=True),
        sa.Column('uploaded_by', sa.String(length=100), nullable=False),
        sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(['recording_id'], ['recordings.id'], ondelete='CASCADE'),
        sa.ForeignKeyConstraint(['uploaded_by_id'], ['users.id'], ondelete='SET NULL'),
        sa.PrimaryKeyConstraint('id'),
        sqlite_autoincrement=True,
    )
    op.create_index(op.f('ix_videos_recording_id'), 'videos', ['recording_id'], unique=False)


def downgrade() -> None:
    op.drop_index(op.f('ix_videos_recording_id'), table_name='videos')
    op.drop_table('videos')
