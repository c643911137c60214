"""Each job's key (owners per key) and the bytes it holds (the store's byte budget).

Revision ID: 0002
Revises: 0001
"""

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.add_column("jobs", sa.Column("key_id", sa.String(32)))
    op.add_column("jobs", sa.Column("stored_bytes", sa.Integer, nullable=False, server_default="0"))
    op.create_index("ix_jobs_key_id_created", "jobs", ["key_id", "created"])
    jobs = sa.table(
        "jobs",
        sa.column("request", sa.LargeBinary),
        sa.column("result", sa.LargeBinary),
        sa.column("stored_bytes", sa.Integer),
    )
    held = sa.func.length(jobs.c.request) + sa.func.coalesce(sa.func.length(jobs.c.result), 0)
    op.execute(jobs.update().values(stored_bytes=held))


def downgrade() -> None:
    op.drop_index("ix_jobs_key_id_created", "jobs")
    op.drop_column("jobs", "stored_bytes")
    op.drop_column("jobs", "key_id")
