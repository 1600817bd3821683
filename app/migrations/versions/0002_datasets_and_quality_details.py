"""Versioned datasets; per-action jerk, outlier reasons and the recorder's host on demos.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-12
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    # Existing demos get empty details; their rows are copied as they are (batch mode).
    with op.batch_alter_table("demos") as batch:
        batch.add_column(sa.Column("jerk_per_action", sa.JSON(), nullable=False, server_default="{}"))
        batch.add_column(sa.Column("outlier_reasons", sa.JSON(), nullable=False, server_default="[]"))
        batch.add_column(sa.Column("recorder_host", sa.String(length=255), nullable=True))
    op.create_table(
        "datasets",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("name", sa.String(length=128), nullable=False),
        sa.Column("description", sa.String(length=10000), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
    )
    op.create_index("ix_datasets_name", "datasets", ["name"], unique=True)
    op.create_table(
        "dataset_versions",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("dataset_id", sa.Integer(), sa.ForeignKey("datasets.id", ondelete="CASCADE"), nullable=False),
        sa.Column("number", sa.Integer(), nullable=False),
        sa.Column("demo_ids", sa.JSON(), nullable=False),
        sa.Column("content_hash", sa.String(length=64), nullable=False),
        sa.Column("filter", sa.JSON(), nullable=True),
        sa.Column("note", sa.String(length=10000), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.UniqueConstraint("dataset_id", "number"),
    )
    op.create_index("ix_dataset_versions_dataset_id", "dataset_versions", ["dataset_id"])


def downgrade() -> None:
    op.drop_table("dataset_versions")
    op.drop_table("datasets")
    with op.batch_alter_table("demos") as batch:
        batch.drop_column("recorder_host")
        batch.drop_column("outlier_reasons")
        batch.drop_column("jerk_per_action")
