"""The labelling page in a real headless Chromium (Debian's package, driven by Playwright),
against a real server: click every joint of every key frame at its true position, save, and
check the reference becomes ready with those labels. Screenshots go to test-artifacts/."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from coach_core.skeleton import JOINT_NAMES

from .conftest import ROOT
from .test_processes import coach_with_reference, embedded_env, serve, stop, wait_for

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
ARTIFACTS = ROOT / "test-artifacts"

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed")


def launch(playwright: Any) -> Any:
    """Debian's Chromium, headless, with the flags a closed network needs."""
    return playwright.chromium.launch(executable_path=CHROMIUM, args=[
        "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"])  # fmt: skip


def signed_in(browser: Any, url: str, key: str, width: int, height: int) -> Any:
    """A page at ``url`` with the API key entered, once the page says it is ready."""
    page = browser.new_page(viewport={"width": width, "height": height})
    page.goto(url)
    page.fill("#api-key", key)
    page.click("#use-key")
    page.wait_for_selector("body[data-ready=true]", timeout=30_000)
    return page


def test_label_every_key_frame_in_the_browser(tmp_path: Path, swing_files):
    from playwright.sync_api import sync_playwright

    ARTIFACTS.mkdir(exist_ok=True)
    process, base = serve(embedded_env(tmp_path), tmp_path)
    try:
        key = httpx.post(f"{base}/v1/coaches", json={"name": "Ann"}).json()["api_key"]
        headers = {"Authorization": f"Bearer {key}"}
        with (swing_files["folder"] / "reference.mp4").open("rb") as handle:
            created = httpx.post(f"{base}/v1/references", headers=headers, data={"name": "model"},
                                 files={"video": ("r.mp4", handle, "video/mp4")}, timeout=60).json()  # fmt: skip
        reference_id = created["reference"]["id"]
        wait_for(
            lambda: httpx.get(created["job"]["url"], headers=headers).json()["state"] == "done",
            120,
            "key frames",
        )
        frames = [
            k["frame"]
            for k in httpx.get(f"{base}/v1/references/{reference_id}", headers=headers).json()[
                "keyframes"
            ]
        ]
        truth = swing_files["reference"].joints
        with sync_playwright() as p:
            browser = launch(p)
            page = signed_in(
                browser, f"{base}/pages/references/{reference_id}/label", key, 1000, 800
            )
            canvas = page.locator("#canvas")
            for i, frame in enumerate(frames):
                assert page.inner_text("#frame-number") == str(frame)
                box = canvas.bounding_box()
                assert box is not None
                for j, name in enumerate(JOINT_NAMES):
                    assert name.replace("_", " ") in page.inner_text("#prompt")
                    x, y = truth[frame, j]
                    page.mouse.click(
                        box["x"] + x * box["width"] / 240, box["y"] + y * box["height"] / 320
                    )
                if i == 0:
                    page.screenshot(path=str(ARTIFACTS / "labelling_page.png"))
                page.click("#next-frame")
            page.click("#save")
            page.wait_for_selector("#status[data-state=saved]", timeout=30_000)
            browser.close()
        wait_for(lambda: httpx.get(f"{base}/v1/references/{reference_id}", headers=headers).json()["status"] == "ready",
                 120, "the reference to be ready")  # fmt: skip
        saved = httpx.get(f"{base}/v1/references/{reference_id}", headers=headers).json()["labels"][
            "keyframes"
        ]
        assert sorted(int(k) for k in saved) == frames
        for frame in frames:
            clicked = np.array([saved[str(frame)][name] for name in JOINT_NAMES])
            # Mouse events and the layout land on whole CSS pixels: a click is within 2 px.
            assert np.abs(clicked - truth[frame]).max() <= 2.5
    finally:
        stop(process)


def test_session_report_and_trial_pages_show_the_json_figures(tmp_path: Path, swing_files):
    from playwright.sync_api import sync_playwright

    ARTIFACTS.mkdir(exist_ok=True)
    process, base = serve(embedded_env(tmp_path), tmp_path)
    try:
        headers, reference, athlete = coach_with_reference(base, swing_files)
        key = headers["Authorization"].removeprefix("Bearer ")
        folder = swing_files["folder"]
        practice = httpx.post(
            f"{base}/v1/sessions", headers=headers, json={"athlete_id": athlete, "name": "range"}
        ).json()["id"]
        trial_ids = []
        for path in (folder / "trial.mp4", folder / "reference.mp4"):
            with path.open("rb") as handle:
                response = httpx.post(f"{base}/v1/trials", headers=headers,
                                      data={"athlete_id": athlete, "reference_id": reference, "session_id": practice},
                                      files={"video": ("t.mp4", handle, "video/mp4")}, timeout=60)  # fmt: skip
            trial_ids.append(response.json()["trial"]["id"])
        for trial_id in trial_ids:
            wait_for(lambda t=trial_id: httpx.get(f"{base}/v1/trials/{t}", headers=headers).json()["status"] == "done",
                     180, "the trials")  # fmt: skip
        report = httpx.get(f"{base}/v1/sessions/{practice}/report", headers=headers).json()
        with sync_playwright() as p:
            browser = launch(p)
            page = signed_in(browser, f"{base}/pages/sessions/{practice}/report", key, 1100, 1400)
            frame = page.frame_locator("#report")
            for trial in report["trials"]:
                row = frame.locator(f'tr[data-trial="{trial["trial_id"]}"]')
                assert (
                    row.locator('td[data-field="tempo_ratio"]').inner_text()
                    == f"{trial['tempo']['ratio']:.2f}"
                )
                height = trial["metrics"]["backswing_height"]["value"]
                assert (
                    row.locator('td[data-field="backswing_height"]').inner_text() == f"{height:.3f}"
                )
            spread = report["consistency"]["tempo_ratio"]["std"]
            assert f"standard deviation {spread:.2f}" in frame.locator("#tempo-spread").inner_text()
            page.screenshot(path=str(ARTIFACTS / "session_report.png"), full_page=True)
            # The report links each trial to its page.
            frame.locator(f'tr[data-trial="{trial_ids[0]}"] a').click()
            page.wait_for_url(f"**/pages/trials/{trial_ids[0]}", timeout=30_000)
            page.wait_for_selector("body[data-ready=true]", timeout=30_000)
            assert page.inner_text("#trial-status") == "done"
            first = next(t for t in report["trials"] if t["trial_id"] == trial_ids[0])
            assert f"ratio {first['tempo']['ratio']:.2f}:1" in page.inner_text("#tempo")
            page.screenshot(path=str(ARTIFACTS / "trial_page.png"), full_page=True)
            browser.close()
    finally:
        stop(process)
