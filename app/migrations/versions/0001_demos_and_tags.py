"""Demos and their tags: the first tables.

Revision ID: 0001
Revises:
Create Date: 2026-12-12
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "demos",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("task", sa.String(length=8), nullable=False),
        sa.Column("start", sa.String(length=16), nullable=False),
        sa.Column("source", sa.String(length=16), nullable=False),
        sa.Column("status", sa.String(length=16), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("updated_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("deleted_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("file_path", sa.String(length=255), nullable=False),
        sa.Column("sha256", sa.String(length=64), nullable=False),
        sa.Column("size_bytes", sa.Integer(), nullable=False),
        sa.Column("recorder_pid", sa.Integer(), nullable=True),
        sa.Column("rating", sa.Integer(), nullable=True),
        sa.Column("notes", sa.String(length=10000), nullable=False),
        sa.Column("excluded", sa.Boolean(), nullable=False),
        sa.Column("operator", sa.String(length=64), nullable=False),
        sa.Column("length", sa.Integer(), nullable=False),
        sa.Column("duration_s", sa.Float(), nullable=False),
        sa.Column("success", sa.Boolean(), nullable=False),
        sa.Column("final_area_error", sa.Float(), nullable=True),
        sa.Column("final_x_error", sa.Float(), nullable=True),
        sa.Column("final_y_error", sa.Float(), nullable=True),
        sa.Column("path_length_m", sa.Float(), nullable=False),
        sa.Column("jerk", sa.Float(), nullable=False),
        sa.Column("outlier", sa.Boolean(), nullable=False),
    )
    for column in (
        "task",
        "start",
        "status",
        "created_at",
        "deleted_at",
        "rating",
        "excluded",
        "operator",
        "outlier",
    ):
        op.create_index(f"ix_demos_{column}", "demos", [column])
    op.create_table(
        "tags",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("name", sa.String(length=64), nullable=False),
    )
    op.create_index("ix_tags_name", "tags", ["name"], unique=True)
    op.create_table(
        "demo_tags",
        sa.Column("demo_id", sa.Integer(), sa.ForeignKey("demos.id", ondelete="CASCADE"), primary_key=True),
        sa.Column("tag_id", sa.Integer(), sa.ForeignKey("tags.id", ondelete="CASCADE"), primary_key=True),
    )
    op.create_index("ix_demo_tags_tag_id", "demo_tags", ["tag_id"])


def downgrade() -> None:
    op.drop_table("demo_tags")
    op.drop_table("tags")
    op.drop_table("demos")
