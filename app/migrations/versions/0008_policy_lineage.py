"""Policies: the parent a policy improves on and its lineage (learning from corrections, HG-DAgger).

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-19
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0008"
down_revision = "0007"
branch_labels = None
depends_on = None


def upgrade() -> None:
    # Every existing policy was trained from scratch: both stay null. Batch mode, as
    # SQLite alters a table by copying it.
    with op.batch_alter_table("policies") as batch:
        batch.add_column(sa.Column("parent_policy_id", sa.Integer(), nullable=True))
        batch.add_column(sa.Column("lineage", sa.JSON(), nullable=True))
        batch.create_index("ix_policies_parent_policy_id", ["parent_policy_id"])


def downgrade() -> None:
    with op.batch_alter_table("policies") as batch:
        batch.drop_index("ix_policies_parent_policy_id")
        batch.drop_column("lineage")
        batch.drop_column("parent_policy_id")
