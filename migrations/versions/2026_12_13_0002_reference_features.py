"""reference features for similarity queries

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-13 03:00:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("reference", schema=None) as batch_op:
        batch_op.add_column(sa.Column("top_features", sa.LargeBinary(), nullable=True))
        batch_op.add_column(sa.Column("motion_features", sa.LargeBinary(), nullable=True))
        batch_op.add_column(
            sa.Column(
                "updated_at",
                sa.DateTime(timezone=True),
                nullable=False,
                server_default=sa.func.now(),
            )
        )


def downgrade() -> None:
    with op.batch_alter_table("reference", schema=None) as batch_op:
        batch_op.drop_column("updated_at")
        batch_op.drop_column("motion_features")
        batch_op.drop_column("top_features")
