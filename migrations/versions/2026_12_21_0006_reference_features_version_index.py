"""an index that answers whether a coach's stored reference features have changed

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-21 21:00:00
"""

from collections.abc import Sequence

from alembic import op

revision: str = "0006"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_index(
        "ix_reference_features_version",
        "reference",
        ["coach_id", "motion", "status", "updated_at"],
    )


def downgrade() -> None:
    op.drop_index("ix_reference_features_version", table_name="reference")
