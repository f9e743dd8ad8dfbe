"""Schemathesis against a local server, and a corpus of bad files, counting 5xx and orphans.

    .venv/bin/python bench/fuzz_api.py [--examples 80]

Creates (once) a virtualenv with schemathesis under bench/.venv-schemathesis, starts the service
on the embedded default in a temporary folder, makes a coach key, and runs schemathesis over the
whole OpenAPI schema (examples, coverage, fuzzing and stateful phases) with the
not_a_server_error check. Then uploads a corpus of corrupt, truncated, empty, huge, mislabelled
and wrong-type files as references and trials. Prints the number of generated requests, the 5xx
responses in the server's log, orphan rows (a reference or trial whose video file is gone) and
orphan files (a stored file no row points to, besides resumable uploads that can still be resumed,
counted apart). Targets: 0 and 0.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import httpx
import sqlalchemy as sa

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from coach_core.synthetic import write_clip  # noqa: E402
from tests.service.test_processes import serve, stop  # noqa: E402


def schemathesis() -> Path:
    venv = HERE / ".venv-schemathesis"
    binary = venv / "bin" / "schemathesis"
    if not binary.exists():
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        subprocess.run(
            [str(venv / "bin" / "pip"), "install", "--quiet", "schemathesis"], check=True
        )
    return binary


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--examples", type=int, default=80)
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="coach-fuzz-"))

    env = {
        **os.environ,
        "COACH_DATABASE_URL": f"sqlite:///{work / 'coach.db'}",
        "COACH_STORAGE_DIR": str(work / "storage"),
        "COACH_MAX_UPLOAD_BYTES": str(5 * 2**20),
    }
    process, base = serve(env, work)
    try:
        key = httpx.post(f"{base}/v1/coaches", json={"name": "fuzz"}).json()["api_key"]
        headers = {"Authorization": f"Bearer {key}"}
        command = [str(schemathesis()), "run", f"{base}/openapi.json"]
        command += ["-H", f"Authorization: Bearer {key}", "-n", str(args.examples)]
        command += ["--checks", "not_a_server_error", "--no-color"]
        run = subprocess.run(command, capture_output=True, text=True)
        generated = re.search(r"(\d+) generated", run.stdout)
        print(f"schemathesis: {generated.group(1) if generated else '?'} generated test cases; "
              f"exit {run.returncode}")  # fmt: skip
        for line in run.stdout.splitlines():
            if ("passed" in line and "generated" in line) or "failed" in line.lower():
                print("  " + line.strip())

        good = work / "good.mp4"
        write_clip(good, motion="golf", width=160, height=120, duration_s=1.0)
        data = good.read_bytes()
        corpus = {
            "empty.mp4": (b"", "video/mp4"),
            "text.mp4": (b"swing notes, not a video", "video/mp4"),
            "truncated.mp4": (data[: len(data) // 3], "video/mp4"),
            "header-only.mp4": (data[:64], "video/mp4"),
            "garbled.mp4": (data[:64] + bytes(reversed(data[64:])), "video/mp4"),
            "image.png": (b"\x89PNG\r\n\x1a\n" + b"0" * 100, "image/png"),
            "huge.mp4": (b"\0" * (6 * 2**20), "video/mp4"),
            "renamed.txt": (data, "text/plain"),
        }
        statuses = {}
        for name, (content, kind) in corpus.items():
            response = httpx.post(f"{base}/v1/references", headers=headers, data={"name": name},
                                  files={"video": (name, content, kind)}, timeout=60)  # fmt: skip
            statuses[name] = response.status_code
        print(
            "bad-file corpus (reference uploads): "
            + ", ".join(f"{n} {s}" for n, s in statuses.items())
        )
    finally:
        stop(process)
    log = (work / "api.log").read_text(errors="replace")
    server_errors = len(re.findall(r'" 5\d\d', log))
    engine = sa.create_engine(f"sqlite:///{work / 'coach.db'}")
    with engine.connect() as connection:
        keys = [row[0] for row in connection.execute(sa.text("select video_key from reference"))]
        keys += [row[0] for row in connection.execute(sa.text("select video_key from trial"))]
    engine.dispose()
    storage = work / "storage"
    files = (
        {str(p.relative_to(storage)) for p in storage.rglob("*") if p.is_file()}
        if storage.exists()
        else set()
    )
    orphan_rows = [k for k in keys if k not in files]
    # A resumable upload the fuzzer opened and left is no orphan while it may still be resumed
    # (``upload.json`` and its pieces, under ``coaches/<coach>/uploads/<id>/``): the sweep
    # removes it once ``COACH_UPLOAD_EXPIRY_S`` has passed.
    pending = {f.rsplit("/", 1)[0] for f in files if f.endswith("/upload.json")}
    in_upload = [f for f in files if any(f.startswith(p + "/") for p in pending)]
    orphan_files = [
        f
        for f in files
        if f not in in_upload and not any(f.startswith(k.rsplit("/", 1)[0]) for k in keys)
    ]
    print(f"5xx responses: {server_errors}; orphan rows: {len(orphan_rows)}; "
          f"orphan files: {len(orphan_files)}; resumable uploads left open "
          f"(swept once expired): {len(pending)}")  # fmt: skip


if __name__ == "__main__":
    main()
