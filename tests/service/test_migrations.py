from __future__ import annotations

import sqlalchemy as sa
from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext

from service.db import Base
from service.models import Coach  # noqa: F401

from .conftest import alembic_config


def test_models_and_migrations_agree(database_url: str):
    command.upgrade(alembic_config(database_url), "head")
    engine = sa.create_engine(database_url)
    with engine.connect() as connection:
        differences = compare_metadata(MigrationContext.configure(connection), Base.metadata)
    engine.dispose()
    assert differences == []


def test_downgrade_to_base_and_up_again(database_url: str):
    config = alembic_config(database_url)
    command.upgrade(config, "head")
    command.downgrade(config, "base")
    engine = sa.create_engine(database_url)
    assert set(sa.inspect(engine).get_table_names()) <= {"alembic_version"}
    engine.dispose()
    command.upgrade(config, "head")
    engine = sa.create_engine(database_url)
    assert {"coach", "trial", "job", "reference"} <= set(sa.inspect(engine).get_table_names())
    engine.dispose()
