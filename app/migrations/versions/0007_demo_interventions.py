"""Demos: a policy rollout's intervention share and policy (the person took over and corrected it).

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-16
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0007"
down_revision = "0006"
branch_labels = None
depends_on = None


def upgrade() -> None:
    # Every existing demo is a take the person drove alone: both stay null. Batch mode, as
    # SQLite alters a table by copying it.
    with op.batch_alter_table("demos") as batch:
        batch.add_column(sa.Column("intervention_share", sa.Float(), nullable=True))
        batch.add_column(sa.Column("policy_id", sa.Integer(), nullable=True))
        batch.create_index("ix_demos_intervention_share", ["intervention_share"])
        batch.create_index("ix_demos_policy_id", ["policy_id"])


def downgrade() -> None:
    with op.batch_alter_table("demos") as batch:
        batch.drop_index("ix_demos_policy_id")
        batch.drop_index("ix_demos_intervention_share")
        batch.drop_column("policy_id")
        batch.drop_column("intervention_share")
