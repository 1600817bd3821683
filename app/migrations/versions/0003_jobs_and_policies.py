"""Training jobs, their metrics and logs, and the policy registry.

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-12
"""

from __future__ import annotations

from typing import Any

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "jobs",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("kind", sa.String(length=16), nullable=False),
        sa.Column("config", sa.JSON(), nullable=False),
        sa.Column("status", sa.String(length=16), nullable=False),
        sa.Column("progress", sa.Float(), nullable=False),
        sa.Column("timesteps_done", sa.Integer(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("started_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("finished_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("heartbeat_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("worker_id", sa.String(length=255), nullable=True),
        sa.Column("attempts", sa.Integer(), nullable=False),
        sa.Column("cancel_requested", sa.Boolean(), nullable=False),
        sa.Column("error", sa.String(length=20000), nullable=True),
        sa.Column("artifacts", sa.JSON(), nullable=False),
        sa.Column("policy_id", sa.Integer(), nullable=True),
    )
    for column in ("kind", "status", "created_at", "policy_id"):
        op.create_index(f"ix_jobs_{column}", "jobs", [column])
    for table in ("job_metrics", "job_logs"):
        columns: list[sa.Column[Any]] = [
            sa.Column("id", sa.Integer(), primary_key=True),
            sa.Column("job_id", sa.Integer(), sa.ForeignKey("jobs.id", ondelete="CASCADE"), nullable=False),
            sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        ]
        if table == "job_metrics":
            columns += [
                sa.Column("timesteps", sa.Integer(), nullable=False),
                sa.Column("values", sa.JSON(), nullable=False),
            ]
        else:
            columns += [
                sa.Column("level", sa.String(length=16), nullable=False),
                sa.Column("message", sa.String(length=20000), nullable=False),
            ]
        op.create_table(table, *columns)
        op.create_index(f"ix_{table}_job_id", table, ["job_id"])
    op.create_table(
        "policies",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("algo", sa.String(length=16), nullable=False),
        sa.Column("task", sa.String(length=8), nullable=False),
        sa.Column("dataset_version_id", sa.Integer(), nullable=True),
        sa.Column("job_id", sa.Integer(), nullable=True),
        sa.Column("seed", sa.Integer(), nullable=False),
        sa.Column("total_timesteps", sa.Integer(), nullable=False),
        sa.Column("metrics", sa.JSON(), nullable=False),
        sa.Column("artifacts", sa.JSON(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
    )
    for column in ("algo", "task", "dataset_version_id", "job_id", "created_at"):
        op.create_index(f"ix_policies_{column}", "policies", [column])


def downgrade() -> None:
    op.drop_table("policies")
    op.drop_table("job_logs")
    op.drop_table("job_metrics")
    op.drop_table("jobs")
