"""One bench run in a fresh process with another checkout's engine: side-by-side benches."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


def run_in(tree: Path, script: Path, *args: str) -> dict[str, Any]:
    """``script args`` run by this interpreter with the checkout ``tree`` first on the path,
    outside any checkout (so that nothing else is imported by accident); the JSON object its
    last line prints, which must name an ``engine`` inside ``tree``. Paths among ``args``
    must be absolute: the run starts in the temporary folder."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run(
        [sys.executable, str(script.resolve()), *args],
        env=env, cwd=tempfile.gettempdir(), capture_output=True, text=True,
    )  # fmt: skip
    if out.returncode != 0:
        raise SystemExit(f"{tree} failed on {' '.join(args)}:\n{out.stderr}")
    result: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
    engine = Path(str(result["engine"]))
    if tree not in engine.parents:
        raise SystemExit(f"the run meant for {tree} imported the engine at {engine}")
    return result


def checkouts(against: Path | None) -> list[tuple[str, Path]]:
    """The checkouts a side-by-side bench runs: this one (``"this"``) and, when given, the
    one at ``against`` (``"against"``), which must hold an engine."""
    trees = [("this", Path(__file__).resolve().parent.parent)]
    if against is not None:
        tree = against.resolve()
        if not (tree / "coach_core").is_dir():
            raise SystemExit(f"--against {against}: no coach_core there")
        trees.append(("against", tree))
    return trees


def in_turn(trees: list[T], run: int) -> list[T]:
    """``trees`` in the order of run number ``run``: each goes first in turn (the first run of
    a round reads the input from disk, and the machine's speed drifts)."""
    start = run % max(len(trees), 1)
    return trees[start:] + trees[:start]
