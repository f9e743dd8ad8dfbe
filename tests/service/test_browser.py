"""The labelling page in a real headless Chromium (Debian's package, driven by Playwright),
against a real server: click every joint of every key frame at its true position, save, and
check the reference becomes ready with those labels. Screenshots go to test-artifacts/."""

from __future__ import annotations

import base64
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

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed"),
]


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


def proposed_reference(base: str, folder: Path) -> tuple[str, dict[str, str], str]:
    """A new coach's key, auth headers, and a reference of ``folder``'s clip whose key frames
    are proposed, waiting for labels."""
    key = httpx.post(f"{base}/v1/coaches", json={"name": "Ann"}).json()["api_key"]
    headers = {"Authorization": f"Bearer {key}"}
    with (folder / "reference.mp4").open("rb") as handle:
        created = httpx.post(f"{base}/v1/references", headers=headers, data={"name": "model"},
                             files={"video": ("r.mp4", handle, "video/mp4")}, timeout=60).json()  # fmt: skip
    wait_for(lambda: httpx.get(created["job"]["url"], headers=headers).json()["state"] == "done",
             120, "key frames")  # fmt: skip
    return key, headers, created["reference"]["id"]


def click_every_joint(page: Any, frame: int, joints: np.ndarray) -> None:
    """On the page showing key frame ``frame`` (of the 240x320 test clip), each joint clicked
    at ``joints`` in the order the page prompts for them."""
    assert page.inner_text("#frame-number") == str(frame)
    box = page.locator("#canvas").bounding_box()
    assert box is not None
    for (x, y), name in zip(joints, JOINT_NAMES, strict=True):
        assert name.replace("_", " ") in page.inner_text("#prompt")
        page.mouse.click(box["x"] + x * box["width"] / 240, box["y"] + y * box["height"] / 320)


def test_label_every_key_frame_in_the_browser(tmp_path: Path, swing_files):
    from playwright.sync_api import sync_playwright

    ARTIFACTS.mkdir(exist_ok=True)
    process, base = serve(embedded_env(tmp_path), tmp_path)
    try:
        key, headers, reference_id = proposed_reference(base, swing_files["folder"])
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
            for i, frame in enumerate(frames):
                click_every_joint(page, frame, truth[frame])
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


def test_two_pages_labelling_one_reference_keep_each_others_frames(tmp_path: Path, swing_files):
    """Two pages open on one reference (two tabs, or two assistants), each labelling its own
    frame and event and saving after the other opened: both frames and both events are kept,
    and each page shows the other's work once it has saved."""
    from playwright.sync_api import sync_playwright

    process, base = serve(embedded_env(tmp_path), tmp_path)
    try:
        key, headers, reference_id = proposed_reference(base, swing_files["folder"])
        url = f"{base}/v1/references/{reference_id}"
        frames = [k["frame"] for k in httpx.get(url, headers=headers).json()["keyframes"]]
        truth = swing_files["reference"].joints
        page_url = f"{base}/pages/references/{reference_id}/label"
        with sync_playwright() as p:
            browser = launch(p)
            pages = [signed_in(browser, page_url, key, 1000, 800) for _ in range(2)]
            for page, frame, event in zip(pages, frames[:2], ("top", "impact"), strict=True):
                if page.inner_text("#frame-number") != str(frame):
                    page.click("#next-frame")
                click_every_joint(page, frame, truth[frame])
                page.select_option("#event", event)
            for page in pages:
                page.click("#save")
                page.wait_for_selector("#status[data-state=saved]", timeout=30_000)
                page.evaluate("document.getElementById('status').dataset.state = ''")
            # The page that saved last holds both frames; the first sees both once it saves.
            pages[0].click("#save")
            pages[0].wait_for_selector("#status[data-state=saved]", timeout=30_000)
            for page in pages:
                shown = page.evaluate(
                    "Object.keys(labels).filter((f) => Object.keys(labels[f]).length)"
                )
                assert sorted(int(f) for f in shown) == sorted(frames[:2])
                assert page.evaluate("events") == {"top": frames[0], "impact": frames[1]}
                # And draws it: the count of what is left takes in the other page's frame.
                assert page.inner_text("#left").startswith(f"{len(frames) - 2} of {len(frames)}")
            browser.close()
        stored = httpx.get(url, headers=headers).json()
        assert sorted(int(k) for k in stored["labels"]["keyframes"]) == sorted(frames[:2])
        assert stored["events"] == {"top": float(frames[0]), "impact": float(frames[1])}
        for frame in frames[:2]:
            clicked = np.array([stored["labels"]["keyframes"][str(frame)][n] for n in JOINT_NAMES])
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
            # Results come first and the drawn videos follow: wait for those too.
            wait_for(lambda t=trial_id: (r := httpx.get(f"{base}/v1/trials/{t}", headers=headers).json())["status"] == "done"
                     and r["results"]["videos"], 180, "the trials and their videos")  # fmt: skip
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
            # On a phone the report scrolls only up and down: neither the page nor the report
            # in it is wider than the screen.
            page.set_viewport_size({"width": 390, "height": 844})
            page.wait_for_function(
                "() => document.querySelector('#report').getBoundingClientRect().width <= 390"
            )
            assert page.evaluate("document.documentElement.scrollWidth") <= 390
            inner = page.frame_locator("#report").locator("html")
            assert inner.evaluate("h => h.scrollWidth <= h.clientWidth + 1")
            assert inner.evaluate("h => h.clientWidth") <= 390
            page.screenshot(path=str(ARTIFACTS / "session_report_phone.png"), full_page=True)
            page.set_viewport_size({"width": 1100, "height": 1400})
            # The report links each trial to its page.
            frame.locator(f'tr[data-trial="{trial_ids[0]}"] a').click()
            page.wait_for_url(f"**/pages/trials/{trial_ids[0]}", timeout=30_000)
            page.wait_for_selector("body[data-ready=true]", timeout=30_000)
            assert page.inner_text("#trial-status") == "done"
            first = next(t for t in report["trials"] if t["trial_id"] == trial_ids[0])
            assert f"ratio {first['tempo']['ratio']:.2f}:1" in page.inner_text("#tempo")
            # Named for a coach: the athlete and the reference, not ids; measures in words,
            # at a precision that means something, beside the reference's value and the
            # athlete's own range over both trials.
            title = page.inner_text("#title")
            assert "Sam" in title
            assert "model" in title
            assert trial_ids[0] not in title
            measured = httpx.get(f"{base}/v1/trials/{trial_ids[0]}", headers=headers).json()
            height = measured["results"]["assessment"]["metrics"]["backswing_height"]
            # Each event's row gives its time and the frame shown for it, as the API has them.
            events = measured["results"]["assessment"]["events"]
            rows = page.locator("#events tr").all_inner_texts()[1:]
            assert [r.split("\t") for r in rows] == [
                [name.capitalize(), f"{events['seconds'][name]:.2f} s", str(frame)]
                for name, frame in events["shown"].items()
            ]
            spread = httpx.get(f"{base}/v1/athletes/{athlete}/metrics", headers=headers).json()
            row = page.locator('tr[data-metric="backswing_height"]')
            assert row.locator("td").first.inner_text() == "Backswing height"
            assert row.locator('td[data-field="value"]').inner_text() == (
                f"{height['value']:.2f} body heights"
            )
            assert height["reference"] is not None
            assert row.locator('td[data-field="reference"]').inner_text() == (
                f"{height['reference']:.2f} body heights"
            )
            least = spread["metrics"]["backswing_height"]
            assert least["trials"] == 2
            assert row.locator('td[data-field="range"]').inner_text() == (
                f"{least['min']:.2f}\u2013{least['max']:.2f} body heights (2 trials)"
            )
            assert row.locator('td[data-field="confidence"]').inner_text().split(":")[0] in (
                "high",
                "medium",
                "low",
            )
            # The likeness to the reference on the 0-100 scale, as the API gives it.
            ranked = measured["results"]["assessment"]["similarity"]["ranking"]
            own = next(r for r in ranked if r["reference"] == measured["reference_id"])
            assert f"likeness {round(own['likeness'])} of 100" in page.inner_text("#likeness")
            # Stills of trial and reference at address, top and impact, drawn in.
            assert "stills" in measured["results"]["plots"]
            stills = page.locator('img[alt="stills"]')
            stills.scroll_into_view_if_needed()
            page.wait_for_function("i => i.complete && i.naturalWidth > 0",
                                   arg=stills.element_handle(), timeout=30_000)  # fmt: skip
            assert stills.evaluate("i => i.naturalHeight > i.naturalWidth / 4")  # two rows
            arm = page.locator('tr[data-metric="lead_arm_angle"] td[data-field="value"]')
            assert arm.inner_text().endswith("°")
            assert "." not in arm.inner_text()
            page.screenshot(path=str(ARTIFACTS / "trial_page.png"), full_page=True)
            # On a phone: the page fits its width, and every video decodes and plays.
            page.set_viewport_size({"width": 390, "height": 844})
            page.reload()
            page.wait_for_selector("body[data-ready=true]", timeout=30_000)
            assert page.evaluate("document.documentElement.scrollWidth") <= 390
            # Every measure whole on the screen, confidence included: nothing to scroll sideways.
            table = page.locator("#metrics")
            assert table.evaluate("t => t.parentElement.scrollWidth <= t.parentElement.clientWidth")
            for cell in page.locator('#metrics td[data-field="confidence"]').all():
                box = cell.bounding_box()
                assert box is not None
                assert box["x"] >= 0
                assert box["x"] + box["width"] <= 390
            videos = page.locator("video")
            assert videos.count() >= 1
            for k in range(videos.count()):
                video = videos.nth(k)
                video.evaluate("v => { v.muted = true; v.currentTime = 0; return v.play(); }")
                # It plays: enough data to go on, and a second of it goes by (the trial's
                # clip lasts more than two).
                assert video.evaluate("v => v.duration") > 2.0
                page.wait_for_function(
                    "v => !v.error && v.readyState >= 3 && v.currentTime >= 1.0",
                    arg=video.element_handle(), timeout=30_000,
                )  # fmt: skip
                width = video.evaluate("v => v.videoWidth")
                assert width > 0
                assert video.bounding_box()["width"] <= 390
                # What it shows is a picture, not a blank: the frame drawn on a canvas has
                # the spread of grey levels of a scene with an athlete in it.
                spread = video.evaluate(FRAME_SPREAD)
                assert spread > 10, (k, spread)
                # Page screenshots leave a video's layer out: the frame it shows, to look at.
                shown = video.evaluate(FRAME_PNG)
                (ARTIFACTS / f"trial_video_{k}.png").write_bytes(base64.b64decode(shown))
            page.screenshot(path=str(ARTIFACTS / "trial_page_phone.png"), full_page=True)
            browser.close()
    finally:
        stop(process)


#: The standard deviation of the grey levels of the frame a video shows now (0 for a blank).
FRAME_SPREAD = """v => {
    const c = document.createElement("canvas");
    c.width = v.videoWidth; c.height = v.videoHeight;
    const g = c.getContext("2d");
    g.drawImage(v, 0, 0);
    const d = g.getImageData(0, 0, c.width, c.height).data;
    let n = 0, sum = 0, squares = 0;
    for (let i = 0; i < d.length; i += 4) {
        const y = 0.299 * d[i] + 0.587 * d[i + 1] + 0.114 * d[i + 2];
        n += 1; sum += y; squares += y * y;
    }
    const mean = sum / n;
    return Math.sqrt(squares / n - mean * mean);
}"""


def test_a_trial_page_opened_before_its_results_fills_in_as_they_come(tmp_path: Path, swing_files):  # type: ignore[no-untyped-def]
    """A coach opens a trial's page on a phone as soon as it is uploaded: the page says it is
    at work, then, without a reload, shows the events and tempo once they are stored and the
    drawn video once it is written, and the video plays."""
    from playwright.sync_api import sync_playwright

    ARTIFACTS.mkdir(exist_ok=True)
    process, base = serve(embedded_env(tmp_path), tmp_path)
    try:
        headers, reference, athlete = coach_with_reference(base, swing_files)
        key = headers["Authorization"].removeprefix("Bearer ")
        with (swing_files["folder"] / "long.mp4").open("rb") as handle:  # 12 s: a few s of work
            accepted = httpx.post(
                f"{base}/v1/trials", headers=headers,
                data={"athlete_id": athlete, "reference_id": reference},
                files={"video": ("t.mp4", handle, "video/mp4")}, timeout=60,
            ).json()  # fmt: skip
        trial_id = accepted["trial"]["id"]
        with sync_playwright() as p:
            browser = launch(p)
            page = signed_in(browser, f"{base}/pages/trials/{trial_id}", key, 390, 844)
            first = page.inner_text("#trial-status")
            assert "being analysed" in page.inner_text("#at-work")
            page.screenshot(path=str(ARTIFACTS / "trial_page_at_work.png"), full_page=True)
            page.wait_for_function(
                "() => document.querySelector('#trial-status')?.textContent === 'done'"
                " && document.querySelector('video')",
                timeout=180_000,
            )
            trial = httpx.get(f"{base}/v1/trials/{trial_id}", headers=headers).json()
            ratio = trial["results"]["assessment"]["tempo"]["ratio"]
            assert f"ratio {ratio:.2f}:1" in page.inner_text("#tempo")
            played = page.evaluate(
                """async () => {
                    const video = document.querySelector("video");
                    await video.play();
                    await new Promise((done) => setTimeout(done, 800));
                    return video.currentTime;
                }"""
            )
            assert played > 0.2
            assert page.locator("#at-work").count() == 0
            assert page.evaluate("document.documentElement.scrollWidth") <= 390
            page.screenshot(path=str(ARTIFACTS / "trial_page_filled_in.png"), full_page=True)
            browser.close()
        assert first in ("queued", "processing"), first
    finally:
        stop(process)


def touch_drag(page: Any, start: tuple[float, float], end: tuple[float, float]) -> None:
    """One finger from ``start`` to ``end`` (page pixels), as a touch screen sends it."""
    client = page.context.new_cdp_session(page)
    client.send("Input.dispatchTouchEvent", {"type": "touchStart", "touchPoints": [{"x": start[0], "y": start[1]}]})  # fmt: skip
    for t in np.linspace(0.2, 1.0, 5):
        x, y = start[0] + t * (end[0] - start[0]), start[1] + t * (end[1] - start[1])
        client.send("Input.dispatchTouchEvent", {"type": "touchMove", "touchPoints": [{"x": x, "y": y}]})  # fmt: skip
    client.send("Input.dispatchTouchEvent", {"type": "touchEnd", "touchPoints": []})
    # The finger rests longer than a double tap lasts before the next touch.
    page.wait_for_timeout(400)


def pinch(page: Any, centre: tuple[float, float], start: float, end: float) -> None:
    """Two fingers about ``centre``, from ``start`` to ``end`` pixels apart."""
    client = page.context.new_cdp_session(page)

    def points(half: float) -> list[dict[str, float]]:
        return [{"x": centre[0] - half, "y": centre[1], "id": 0},
                {"x": centre[0] + half, "y": centre[1], "id": 1}]  # fmt: skip

    client.send(
        "Input.dispatchTouchEvent", {"type": "touchStart", "touchPoints": points(start / 2)}
    )
    for d in np.linspace(start, end, 6)[1:]:
        client.send("Input.dispatchTouchEvent", {"type": "touchMove", "touchPoints": points(d / 2)})
    client.send("Input.dispatchTouchEvent", {"type": "touchEnd", "touchPoints": []})


def on_screen(page: Any, point: np.ndarray) -> tuple[float, float]:
    """Page pixels of image point ``point`` under the page's current zoom and pan."""
    return tuple(page.evaluate(  # type: ignore[no-any-return]
        """([x, y]) => { const c = document.getElementById("canvas"), b = c.getBoundingClientRect();
            const [cx, cy] = toCanvas([x, y]);
            return [b.left + c.clientLeft + cx * c.clientWidth / c.width,
                    b.top + c.clientTop + cy * c.clientHeight / c.height]; }""",
        [float(point[0]), float(point[1])],
    ))  # fmt: skip


def test_a_coach_labels_a_reference_by_touch_on_a_tablet(tmp_path: Path, swing_files):
    """At 768x1024 with touch only: the first key frame tapped joint by joint (one point
    corrected by a drag, one placed zoomed in by a pinch), the rest confirmed from the page's
    proposals or dragged where they are off, until the reference is ready."""
    from playwright.sync_api import sync_playwright

    ARTIFACTS.mkdir(exist_ok=True)
    process, base = serve(embedded_env(tmp_path), tmp_path)
    try:
        key, headers, reference_id = proposed_reference(base, swing_files["folder"])
        truth = swing_files["reference"].joints
        torso = float(np.median(np.linalg.norm(truth[:, 1] - truth[:, 8], axis=1)))
        with sync_playwright() as p:
            browser = launch(p)
            context = browser.new_context(viewport={"width": 768, "height": 1024}, has_touch=True,
                                          is_mobile=True, device_scale_factor=2)  # fmt: skip
            page = context.new_page()
            page.goto(f"{base}/pages/references/{reference_id}/label")
            page.fill("#api-key", "not-a-key")
            page.tap("#use-key")
            page.wait_for_selector("#status[data-state=error]", timeout=30_000)
            assert "API key was refused" in page.inner_text("#status")
            page.fill("#api-key", key)
            page.tap("#use-key")
            page.wait_for_selector("body[data-ready=true]", timeout=30_000)
            # The page fits the tablet: nothing to scroll sideways, and the frame, the joint list
            # and the confirm button are all in view at once.
            assert page.evaluate("document.documentElement.scrollWidth") <= 768
            for selector in ("#canvas", "#joints", "#confirm"):
                box = page.locator(selector).bounding_box()
                assert box is not None, selector
                assert box["y"] >= 0, selector
                assert box["y"] + box["height"] <= 1024, selector
            first = int(page.inner_text("#frame-number"))
            for j, name in enumerate(JOINT_NAMES):
                assert name.replace("_", " ") in page.inner_text("#prompt")
                target = truth[first, j] + (np.array([9.0, 6.0]) if name == "head" else 0.0)
                if name == "left_wrist":
                    # Zoomed in by a pinch about the wrist, the tap lands as precisely.
                    pinch(page, on_screen(page, truth[first, j]), 60, 180)
                    assert page.evaluate("view.zoom") > 2.0
                    # The pinch placed nothing: the wrist is still to be tapped.
                    assert "left_wrist" not in page.evaluate(f"labels['{first}'] || {{}}")
                    assert page.inner_text("#status") == ""
                    page.screenshot(path=str(ARTIFACTS / "labelling_zoomed.png"))
                page.touchscreen.tap(*on_screen(page, target))
                if name == "left_wrist":
                    page.tap("#zoom-reset")
            # The head was tapped off its place: dragged back by touch.
            page.tap('#joints li[data-joint="head"]')
            touch_drag(
                page,
                on_screen(page, truth[first, 0] + [9.0, 6.0]),
                on_screen(page, truth[first, 0]),
            )
            page.screenshot(path=str(ARTIFACTS / "labelling_tablet_first.png"))
            page.tap("#confirm")
            dragged, shot = 0, False
            for _ in range(60):
                page.wait_for_selector("body[data-ready=true]:not([data-busy])", timeout=30_000)
                if "Every key frame is confirmed" in page.inner_text("#status"):
                    break
                frame = int(page.inner_text("#frame-number"))
                proposal = page.evaluate(f"proposals['{frame}'].joints")
                for j, name in enumerate(JOINT_NAMES):
                    point = proposal[name]
                    if (
                        point is not None
                        and np.hypot(
                            point["x"] - truth[frame, j, 0], point["y"] - truth[frame, j, 1]
                        )
                        <= 0.1 * torso
                    ):
                        continue
                    page.wait_for_timeout(350)  # a coach's pace: taps apart, not a double tap
                    page.tap(f'#joints li[data-joint="{name}"]')
                    page.wait_for_function(f"() => JOINTS[joint] === '{name}'", timeout=5_000)
                    if point is None:
                        page.touchscreen.tap(*on_screen(page, truth[frame, j]))
                    else:
                        a, b = (
                            on_screen(page, np.array([point["x"], point["y"]])),
                            on_screen(page, truth[frame, j]),
                        )
                        touch_drag(page, a, b)
                        dragged += 1
                    # The page has taken the point (and re-sorted its list, doubtful first)
                    # before the next tap on the list.
                    page.wait_for_function(f"() => '{name}' in pointsOf({frame})", timeout=5_000)
                if dragged and not shot:
                    page.screenshot(path=str(ARTIFACTS / "labelling_tablet_proposals.png"))
                    shot = True
                # A finger lifts for longer than a double tap lasts before it taps the button.
                page.wait_for_timeout(400)
                page.tap("#confirm")
                page.wait_for_selector("body[data-ready=true]:not([data-busy])", timeout=30_000)
            else:
                raise AssertionError("the page never said every key frame was confirmed")
            # The page says when the reference is ready, without a reload.
            page.wait_for_function(
                "() => document.querySelector('#status').textContent.includes('is ready')",
                timeout=120_000,
            )
            page.screenshot(path=str(ARTIFACTS / "labelling_tablet_done.png"))
            browser.close()
        assert dragged > 0
        wait_for(lambda: httpx.get(f"{base}/v1/references/{reference_id}", headers=headers).json()["status"] == "ready",
                 120, "the reference to be ready")  # fmt: skip
        saved = httpx.get(f"{base}/v1/references/{reference_id}", headers=headers).json()
        labels = saved["labels"]["keyframes"]
        assert sorted(int(k) for k in labels) == [k["frame"] for k in saved["keyframes"]]
        for frame, points in labels.items():
            placed = np.array([points[name] for name in JOINT_NAMES], dtype=float)
            assert np.all(
                np.linalg.norm(placed - truth[int(frame)], axis=1) <= 0.1 * torso + 1.5
            ), frame
        # The corrected head and the pinched wrist landed where the fingers put them.
        first_points = np.array([labels[str(first)][n] for n in JOINT_NAMES], dtype=float)
        assert np.abs(first_points - truth[first]).max() <= 1.5
    finally:
        stop(process)


def test_the_api_documents_open_without_internet(tmp_path: Path):
    """Swagger UI and ReDoc come from the service itself: with every request to another host
    refused, both draw the API's operations."""
    from playwright.sync_api import sync_playwright

    process, base = serve(embedded_env(tmp_path), tmp_path)
    elsewhere: list[tuple[str, str]] = []

    def local_only(route: Any) -> None:
        if route.request.url.startswith(base):
            route.continue_()
        else:
            elsewhere.append((route.request.resource_type, route.request.url))
            route.abort()

    try:
        with sync_playwright() as playwright:
            browser = launch(playwright)
            page = browser.new_page(viewport={"width": 1200, "height": 900})
            page.route("**/*", local_only)
            page.goto(f"{base}/docs")
            page.wait_for_selector(".opblock", timeout=30_000)
            assert page.locator(".opblock").count() > 35  # every operation, drawn
            assert page.locator("button.authorize").count() == 1  # the bearer scheme
            page.screenshot(path=str(ARTIFACTS / "api_docs.png"))
            page.goto(f"{base}/redoc")
            page.wait_for_selector("text=Start a resumable upload", timeout=30_000)
            page.screenshot(path=str(ARTIFACTS / "api_redoc.png"))
            browser.close()
    finally:
        stop(process)
    # Nothing the pages run on came from elsewhere (ReDoc's bundle asks a CDN for its small
    # "by Redocly" logo, which goes without).
    assert [url for kind, url in elsewhere if kind != "image"] == []


#: The frame a video shows now, as a PNG (base64).
FRAME_PNG = """v => {
    const c = document.createElement("canvas");
    c.width = v.videoWidth; c.height = v.videoHeight;
    c.getContext("2d").drawImage(v, 0, 0);
    return c.toDataURL("image/png").split(",")[1];
}"""
