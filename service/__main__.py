"""``python -m service``: apply the migrations, then serve the API (embedded mode by default)."""

from __future__ import annotations

import argparse
from pathlib import Path

import uvicorn
from alembic import command
from alembic.config import Config

from .settings import get_settings


def project_root() -> Path:
    """Where alembic.ini and migrations/ are: beside the package in a checkout, else the
    working directory (an installed package, as in the Docker image)."""
    for folder in (Path(__file__).resolve().parent.parent, Path.cwd()):
        if (folder / "alembic.ini").is_file():
            return folder
    raise SystemExit("alembic.ini not found: run from the project folder")


def upgrade(database_url: str) -> None:
    root = project_root()
    config = Config(str(root / "alembic.ini"))
    config.set_main_option("script_location", str(root / "migrations"))
    config.set_main_option("sqlalchemy.url", database_url)
    command.upgrade(config, "head")


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m service")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=8000)
    args = parser.parse_args()
    settings = get_settings()
    upgrade(settings.database_url)
    print(f"Virtual Coach API on http://{args.host}:{args.port} (docs at /docs); "
          f"database {settings.database_url}, storage {settings.storage_dir}, "
          f"worker {settings.worker}", flush=True)  # fmt: skip
    uvicorn.run("service.app:create_app", factory=True, host=args.host, port=args.port)


if __name__ == "__main__":
    main()
