"""Jobs: the phase a running job is in (loading demos, training, exporting, evaluating k/N).

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-18
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0006"
down_revision = "0005"
branch_labels = None
depends_on = None


def upgrade() -> None:
    # Existing jobs have no phase (the page then shows their progress as before); batch
    # mode, as SQLite alters a table by copying it.
    with op.batch_alter_table("jobs") as batch:
        batch.add_column(sa.Column("phase", sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.drop_column("phase")
