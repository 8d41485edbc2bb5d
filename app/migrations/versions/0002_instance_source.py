"""Where each annotated instance's points came from: annotations.source.

``suggested`` (a machine suggestion accepted unchanged), ``edited`` (a suggestion the
annotator then changed) or ``manual``; existing rows become ``manual``.

Revision ID: 0002_instance_source
Revises: 0001
Create Date: 2026-12-15
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0002_instance_source"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("annotations") as batch:
        batch.add_column(sa.Column("source", sa.String(length=16), nullable=False,
                                   server_default="manual"))
        batch.create_check_constraint(op.f("ck_annotations_source"),
                                      "source IN ('suggested', 'edited', 'manual')")


def downgrade() -> None:
    with op.batch_alter_table("annotations") as batch:
        batch.drop_constraint(op.f("ck_annotations_source"), type_="check")
        batch.drop_column("source")
