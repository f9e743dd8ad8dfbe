"""``python -m service`` will not serve open registration beyond this machine, nor several API
processes with the embedded worker."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from service.__main__ import loopback, processes_problem, registration_problem


def test_loopback_addresses_are_told_from_others():
    for host in ("127.0.0.1", "localhost", "::1", "127.0.0.2"):
        assert loopback(host), host
    for host in ("0.0.0.0", "::", "192.0.2.10", "no-such-host.invalid"):
        assert not loopback(host), host


def test_open_registration_is_refused_only_beyond_this_machine():
    assert registration_problem("127.0.0.1", None, False) is None
    assert registration_problem("0.0.0.0", "a-long-secret-token", False) is None
    assert registration_problem("0.0.0.0", None, True) is None
    problem = registration_problem("0.0.0.0", None, False)
    assert problem is not None
    assert "COACH_ADMIN_TOKEN" in problem


def refused_start(tmp_path: Path, arguments: list[str], **settings: str) -> str:
    """What ``python -m service`` says on refusing to start with these ``COACH_`` settings
    (and no others): it ends with code 1, without a traceback, before touching the database."""
    environment = {
        **{k: v for k, v in os.environ.items() if not k.startswith("COACH_")},
        "COACH_DATABASE_URL": f"sqlite:///{tmp_path / 'coach.db'}",
        "COACH_STORAGE_DIR": str(tmp_path / "storage"),
        **settings,
    }
    done = subprocess.run(
        [sys.executable, "-m", "service", *arguments],
        capture_output=True, text=True, env=environment, timeout=120,
    )  # fmt: skip
    assert done.returncode == 1
    assert "Traceback" not in done.stderr
    assert not (tmp_path / "coach.db").exists()  # refused before touching anything
    return done.stderr


def test_the_server_says_why_it_will_not_start(tmp_path):
    said = refused_start(tmp_path, ["--host", "0.0.0.0", "--port", "0"])
    assert "lets anyone who reaches it register a coach" in said


def test_the_embedded_pool_follows_the_cores(monkeypatch):
    from service import settings as module

    for cores, expected in ((1, 1), (2, 1), (3, 2), (8, 4), (64, 4)):
        monkeypatch.setattr(module.os, "cpu_count", lambda c=cores: c)
        assert module.default_worker_processes() == expected, cores
    monkeypatch.setattr(module.os, "cpu_count", lambda: None)
    assert module.default_worker_processes() == 1
    monkeypatch.delenv("COACH_WORKER_PROCESSES", raising=False)
    monkeypatch.setattr(module.os, "cpu_count", lambda: 8)
    assert module.Settings().worker_processes == 4
    monkeypatch.setenv("COACH_WORKER_PROCESSES", "2")
    assert module.Settings().worker_processes == 2


def test_api_processes_follow_the_cores_only_where_jobs_run_elsewhere(monkeypatch):
    from service import settings as module

    monkeypatch.delenv("COACH_API_PROCESSES", raising=False)
    monkeypatch.setattr(module.os, "cpu_count", lambda: 6)
    assert module.Settings(worker="celery").serving_processes() == 6
    assert module.Settings(worker="inprocess").serving_processes() == 1
    monkeypatch.setenv("COACH_API_PROCESSES", "3")
    assert module.Settings(worker="celery").serving_processes() == 3
    assert processes_problem(3, "celery") is None
    assert processes_problem(1, "inprocess") is None
    problem = processes_problem(3, "inprocess")
    assert problem is not None
    assert "COACH_WORKER=celery" in problem


def test_several_api_processes_with_the_embedded_worker_are_refused(tmp_path):
    said = refused_start(tmp_path, ["--port", "0"], COACH_API_PROCESSES="2")
    assert "COACH_API_PROCESSES=2 needs COACH_WORKER=celery" in said


def test_a_setting_out_of_its_range_is_named_with_its_rule(tmp_path):
    said = refused_start(
        tmp_path, ["--port", "0"], COACH_ADMIN_TOKEN="short", COACH_WORKER_PROCESSES="0"
    )
    assert said.strip() == (
        "python -m service: COACH_WORKER_PROCESSES: Input should be greater than or equal to 1; "
        "COACH_ADMIN_TOKEN: String should have at least 12 characters"
    )
    assert "short" not in said  # a token's value, even a wrong one, is not repeated
