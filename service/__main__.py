"""``python -m service``: apply the migrations, then serve the API (embedded mode by default)."""

from __future__ import annotations

import argparse
import ipaddress
import socket
from pathlib import Path

import uvicorn
from alembic import command
from alembic.config import Config

from .settings import SettingsError, get_settings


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


def loopback(host: str) -> bool:
    """Whether every address ``host`` names is this machine's own (127.0.0.1, ::1, localhost)."""
    try:
        found = {str(info[4][0]) for info in socket.getaddrinfo(host, None)}
    except socket.gaierror:
        return False
    return bool(found) and all(ipaddress.ip_address(a.split("%")[0]).is_loopback for a in found)


def registration_problem(host: str, admin_token: str | None, open_registration: bool) -> str | None:
    """Why serving on ``host`` would let anyone who reaches it register a coach, if it would."""
    if admin_token is not None or open_registration or loopback(host):
        return None
    return (
        f"serving on {host} lets anyone who reaches it register a coach: set COACH_ADMIN_TOKEN "
        "(12 characters or more; registering then needs it as X-Admin-Token), or "
        "COACH_OPEN_REGISTRATION=true on a closed network"
    )


def processes_problem(processes: int, worker: str) -> str | None:
    """Why the API cannot be served by ``processes`` processes with this worker, if it cannot."""
    if processes > 1 and worker != "celery":
        return (
            f"COACH_API_PROCESSES={processes} needs COACH_WORKER=celery: the embedded worker "
            "runs its jobs inside the one API process (leave COACH_API_PROCESSES unset, or 1)"
        )
    return None


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m service")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=8000)
    args = parser.parse_args()
    try:
        settings = get_settings()
    except SettingsError as error:
        raise SystemExit(f"python -m service: {error}") from None
    problem = registration_problem(args.host, settings.admin_token, settings.open_registration)
    processes = settings.serving_processes()
    problem = problem or processes_problem(processes, settings.worker)
    if problem is not None:
        raise SystemExit(f"python -m service: {problem}")
    upgrade(settings.database_url)
    print(f"Virtual Coach API on http://{args.host}:{args.port} (docs at /docs); "
          f"database {settings.database_url}, storage {settings.storage_dir}, "
          f"worker {settings.worker}, {processes} API process"
          f"{'es' if processes > 1 else ''}", flush=True)  # fmt: skip
    uvicorn.run(
        "service.app:create_app", factory=True, host=args.host, port=args.port, workers=processes
    )


if __name__ == "__main__":
    main()
