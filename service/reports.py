"""Per-session reports: the same figures as JSON, as a self-contained HTML page and as PDF.

No FastAPI here; the API renders what these functions return.
"""

from __future__ import annotations

import base64
import html
import io
import json
import uuid
from pathlib import Path
from string import Template
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from sqlalchemy.orm import Session

from coach_core.backswing import pose_at
from coach_core.errors import CoachError
from coach_core.events import detect_golf_events
from coach_core.pace import hand_height
from coach_core.plots import plain
from coach_core.similarity import (
    classical_mds,
    dissimilarity_matrix,
    likeness,
    pose_dissimilarity,
)

from . import repository as repo
from .errors import Conflict
from .models import Athlete, Coach, PracticeSession
from .schemas import SessionReportOut
from .services import get_owned, load_joints
from .states import PENDING, TrialStatus
from .storage import Storage, owned_folder

COLUMNS = (
    ("backswing_s", "backswing (s)", 2),
    ("downswing_s", "downswing (s)", 2),
    ("tempo_ratio", "tempo", 2),
    ("backswing_height", "backswing height", 3),
    ("lead_arm_angle", "lead arm (deg)", 1),
    ("spine_tilt_top", "spine tilt at top (deg)", 1),
    ("likeness", "likeness to reference (0-100)", 0),
)

LIKENESS_SCALE = (
    "Likeness is out of 100: 100 is the reference's own motion; 85 means the joints lay 15% of "
    "the pose's size from the reference's, once size, place and turn are set aside."
)

PAGE = Template("""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>Session report: $title</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>
body { font-family: system-ui, sans-serif; margin: 2em; max-width: 1000px }
table { border-collapse: collapse } td, th { border: 1px solid #ccc; padding: 4px 8px }
td { text-align: right } img { max-width: 100% }
/* On a phone each trial is a card of labelled lines: nothing to scroll sideways. */
@media (max-width: 600px) {
  body { margin: 1em }
  #trials, #trials tbody, #trials tr, #trials th, #trials td { display: block }
  #trials tr.head { display: none }
  #trials tr { border: 1px solid #ccc; margin: 0 0 0.8em; padding: 0.3em 0.6em }
  #trials th, #trials td { border: none; padding: 2px 0; text-align: left }
  #trials td::before { content: attr(data-label) ": "; color: #555 }
}
</style></head>
<body><h1>$title</h1>
<p id="count">$count</p>
<h2>Trials</h2>
<table id="trials"><tr class="head"><th>trial</th>$headers</tr>
$rows
</table>
<h2>Consistency</h2>
<p id="tempo-spread">Tempo ratio: $tempo_spread.</p>
<p id="height-spread">Backswing height: $height_spread.</p>
<h2>Against the reference</h2>
<p id="scale">$scale</p>
<p id="most">Most like the reference: $most.</p>
<p id="least">Least like the reference: $least.</p>
$images
</body></html>""")


def _spread(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"mean": None, "std": None, "min": None, "max": None}
    a = np.asarray(values, dtype=float)
    return {
        "mean": float(a.mean()),
        "std": float(a.std()),
        "min": float(a.min()),
        "max": float(a.max()),
    }


def _trial_row(trial: Any) -> dict[str, Any]:
    a = trial.results["assessment"]
    similarity = a.get("similarity") or {}
    ranking = similarity.get("ranking") or []
    own = str(trial.reference_id)
    distance = next((r["distance"] for r in ranking if r["reference"] == own), None)
    measure = similarity.get("measure", "procrustes")
    metrics = {
        name: {key: value[key] for key in ("value", "confidence", "unit", "reason")}
        for name, value in a["metrics"].items()
    }
    return {
        "trial_id": str(trial.id),
        "created_at": trial.created_at.isoformat(),
        "reference_id": own,
        "events_s": a["events"]["seconds"],
        "tempo": a["tempo"],
        "metrics": metrics,
        "distance_to_reference": distance,
        "likeness_to_reference": None
        if distance is None
        else round(likeness(distance, measure), 1),
        "differs_most_in": {"joints": similarity.get("joints"), "phases": similarity.get("phases")},
        "view": a["view"],
    }


def _extreme(rows: list[dict[str, Any]], pick: Any) -> dict[str, Any] | None:
    candidates = [r for r in rows if r["distance_to_reference"] is not None]
    if not candidates:
        return None
    row = pick(candidates, key=lambda r: r["distance_to_reference"])
    return {
        "trial_id": row["trial_id"],
        "distance": row["distance_to_reference"],
        "likeness": row["likeness_to_reference"],
        "differs_most_in": row["differs_most_in"],
    }


def session_report(
    session: Session, storage: Storage, coach: Coach, session_id: uuid.UUID
) -> dict[str, Any]:
    """The report of one practice session. Keys starting with "_" carry plotting data."""
    practice = get_owned(session, PracticeSession, coach, session_id, "session")
    athlete = get_owned(session, Athlete, coach, practice.athlete_id, "athlete")
    trials = list(repo.session_trials(session, coach.id, session_id))
    done = analysed(trials)
    if not done:
        raise Conflict(f"session {session_id} has no analysed trial yet", field="session_id")
    rows = [_trial_row(t) for t in done]
    tops: list[np.ndarray] = []
    names: list[str] = []
    curves = []
    for number, trial in enumerate(done, 1):
        assessment = (trial.results or {})["assessment"]
        data = load_joints(storage, str(trial.joints_key))
        tops.append(pose_at(data["joints"], assessment["events"]["frames"]["top"]))
        names.append(f"trial {number}")
        curve = np.asarray(assessment["pace"]["hand_height"], dtype=float)
        curves.append((curve, data["fps"], assessment["events"]["seconds"]["top"]))
    reference_curves = []
    for reference_id in sorted({t.reference_id for t in done}, key=str):
        reference = repo.reference(session, reference_id)
        if reference is None or not reference.joints_key:
            continue
        data = load_joints(storage, reference.joints_key)
        try:
            events = detect_golf_events(data["joints"], data["fps"])
        except CoachError:
            continue
        tops.append(pose_at(data["joints"], events.frames["top"]))
        names.append(f"reference {reference.name}")
        curve = hand_height(data["joints"])
        reference_curves.append((curve, data["fps"], events.seconds["top"], reference.name))
    mds = None
    if len(tops) >= 3:
        matrix = dissimilarity_matrix(tops, pose_dissimilarity)
        coordinates = np.round(classical_mds(np.sqrt(matrix)), 5).tolist()
        mds = {"items": names, "coordinates": coordinates}
    ratios = [r["tempo"]["ratio"] for r in rows if r["tempo"]["ratio"] is not None]
    heights = [
        r["metrics"]["backswing_height"]["value"]
        for r in rows
        if r["metrics"]["backswing_height"]["value"] is not None
    ]
    return {
        "session": {"id": str(practice.id), "name": practice.name, "athlete": athlete.name},
        "trials": rows,
        "pending": [str(t.id) for t in trials if t not in done],
        "consistency": {"tempo_ratio": _spread(ratios), "backswing_height": _spread(heights)},
        "most_like_reference": _extreme(rows, min),
        "least_like_reference": _extreme(rows, max),
        "mds_backswing_tops": mds,
        "_curves": curves,
        "_reference_curves": reference_curves,
    }


def analysed(trials: list[Any]) -> list[Any]:
    """The trials a report is made of: analysed, with their joints and an assessment."""
    return [
        t for t in trials
        if t.status == TrialStatus.DONE and t.joints_key and (t.results or {}).get("assessment")
    ]  # fmt: skip


def stored_report(
    session: Session, storage: Storage, coach: Coach, session_id: uuid.UUID, name: str
) -> Path | None:
    """The report file ``name`` (report.json or report.pdf) the worker wrote once the
    session's last trial was analysed, while it is current: no trial of the session pending,
    and the same trials analysed as it holds. None otherwise (a trial added, reanalysed or
    removed since): the report is then computed afresh."""
    get_owned(session, PracticeSession, coach, session_id, "session")
    trials = list(repo.session_trials(session, coach.id, session_id))
    if any(t.status in PENDING for t in trials):
        return None
    folder = owned_folder(coach.id, "sessions", session_id)
    summary, wanted = storage.path(f"{folder}/report.json"), storage.path(f"{folder}/{name}")
    if not (summary.is_file() and wanted.is_file()):
        return None
    try:
        held = {row["trial_id"] for row in json.loads(summary.read_text())["trials"]}
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return wanted if held == {str(t.id) for t in analysed(trials)} else None


def public(report: dict[str, Any]) -> dict[str, Any]:
    """The JSON document (without the plotting data), as its schema writes it: the report the
    worker stores and the one computed for a request read the same."""
    document = {k: v for k, v in report.items() if not k.startswith("_")}
    return SessionReportOut.model_validate(document).model_dump(mode="json")


def _png(figure: Figure) -> str:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    return base64.b64encode(buffer.getvalue()).decode()


def report_figures(report: dict[str, Any]) -> dict[str, Figure]:
    """Every trial's hand-height curve aligned at its top, over the reference's; and the MDS
    map of the backswing tops (figs. 7.8-7.10), when there are three poses or more."""
    figures = {}
    figure = Figure(figsize=(8, 4), dpi=100)
    axis = figure.add_subplot()
    for i, (curve, fps, top) in enumerate(report["_curves"], 1):
        axis.plot(np.arange(curve.size) / fps - top, curve, lw=1.5, label=f"trial {i}")
    for curve, fps, top, name in report["_reference_curves"]:
        t = np.arange(curve.size) / fps - top
        axis.plot(t, curve, color="black", lw=2.5, ls="--", label=plain(f"reference {name}"))
    axis.axvline(0.0, color="grey", lw=1, ls=":")
    axis.set_xlabel("time from the top of the backswing (s)")
    axis.set_ylabel("hands above body centre (body heights)")
    axis.set_title("Pace: the hands' height through every trial of the session")
    axis.legend(fontsize=8)
    axis.grid(alpha=0.3)
    figure.tight_layout()
    figures["pace"] = figure
    mds = report["mds_backswing_tops"]
    if mds:
        figure = Figure(figsize=(5, 5), dpi=100)
        axis = figure.add_subplot()
        points = np.asarray(mds["coordinates"], dtype=float)
        span = float(np.ptp(points, axis=0).max()) if points.size else 0.0
        # Poses that land on one spot share one label ("trial 1, trial 2").
        groups: list[tuple[np.ndarray, list[str]]] = []
        for point, name in zip(points, mds["items"], strict=True):
            for place, names in groups:
                if np.linalg.norm(place - point) <= 0.02 * span:
                    names.append(name)
                    break
            else:
                groups.append((point, [name]))
        for (x, y), names in groups:
            is_reference = any(n.startswith("reference") for n in names)
            axis.scatter(
                [x], [y], marker="*" if is_reference else "o", s=160 if is_reference else 50,
                color="black" if is_reference else "#dd8452",
            )  # fmt: skip
            axis.annotate(
                plain(", ".join(names)), (x, y), textcoords="offset points", xytext=(5, 5),
                fontsize=8,
            )  # fmt: skip
        axis.set_title("Backswing tops: the closer, the more alike (eq. 6.1)")
        # The map keeps only the poses' distances to each other: its axes carry no unit.
        axis.set_xticks([])
        axis.set_yticks([])
        axis.set_aspect("equal", adjustable="datalim")
        axis.margins(0.25)
        figure.tight_layout()
        figures["mds"] = figure
    return figures


def report_plots(report: dict[str, Any]) -> dict[str, str]:
    """The figures of :func:`report_figures` as base64 PNGs."""
    return {name: _png(figure) for name, figure in report_figures(report).items()}


def render_pdf(report: dict[str, Any]) -> bytes:
    """The report as a PDF (A4): the trials' table, consistency and likeness to the reference
    on the first page, then the pace curves and the map of backswing tops."""
    from matplotlib.backends.backend_pdf import PdfPages
    from matplotlib.transforms import Bbox

    buffer = io.BytesIO()
    s = report["session"]
    with PdfPages(
        buffer, metadata={"Title": f"Session report: {s['athlete']}: {s['name']}"}
    ) as pdf:
        page = Figure(figsize=(8.27, 11.69))
        page.text(0.07, 0.95, plain(f"{s['athlete']}: {s['name']}"), fontsize=16, weight="bold")
        page.text(0.07, 0.925, _count(report), fontsize=10)
        rows = [
            [f"trial {i}"] + [_number(_cells(row)[key], digits) for key, _, digits in COLUMNS]
            for i, row in enumerate(report["trials"], 1)
        ][:24]
        # One line a row, two for the headings: the text goes on below the table.
        height = 0.022 * (len(rows) + 2)
        table = page.add_axes((0.07, 0.9 - height, 0.86, height))
        table.axis("off")
        headings = ["trial"] + [_two_lines(label) for _, label, _ in COLUMNS]
        drawn = table.table(cellText=rows, colLabels=headings, loc="upper center",
                            cellLoc="right", bbox=Bbox.from_bounds(0, 0, 1, 1))  # fmt: skip
        drawn.auto_set_font_size(False)
        drawn.set_fontsize(7)
        for (row, _), cell in drawn.get_celld().items():
            cell.set_height(2 / (len(rows) + 2) if row == 0 else 1 / (len(rows) + 2))
        top = 0.9 - height - 0.05
        consistency = report["consistency"]
        lines = [
            "Consistency",
            f"Tempo ratio: {_spread_text(consistency['tempo_ratio'], 2)}.",
            f"Backswing height: {_spread_text(consistency['backswing_height'], 3)}.",
            "",
            "Against the reference",
            LIKENESS_SCALE,
            f"Most like the reference: {_which(report, report['most_like_reference'])}.",
            f"Least like the reference: {_which(report, report['least_like_reference'])}.",
        ]
        if len(report["trials"]) > len(rows):
            lines.insert(0, f"(the table shows the first {len(rows)} of {len(report['trials'])})")
        for k, line in enumerate(lines):
            bold = line in ("Consistency", "Against the reference")
            page.text(0.07, top - 0.025 * k, plain(line), fontsize=12 if bold else 9,
                      weight="bold" if bold else "normal", wrap=True)  # fmt: skip
        pdf.savefig(page)
        for figure in report_figures(report).values():
            pdf.savefig(figure)
    return buffer.getvalue()


def _two_lines(label: str) -> str:
    """A column heading broken in two near its middle, at a space."""
    spaces = [i for i, c in enumerate(label) if c == " "]
    if not spaces:
        return label
    cut = min(spaces, key=lambda i: abs(i - len(label) / 2))
    return label[:cut] + "\n" + label[cut + 1 :]


def _count(report: dict[str, Any]) -> str:
    pending, done = len(report["pending"]), len(report["trials"])
    return f"{done} analysed trial{'' if done == 1 else 's'}" + (
        f", {pending} still processing" if pending else ""
    )


def _spread_text(d: dict[str, Any], digits: int) -> str:
    return (
        f"mean {_number(d['mean'], digits)}, standard deviation {_number(d['std'], digits)}, "
        f"range {_number(d['min'], digits)} to {_number(d['max'], digits)}"
    )


def _which(report: dict[str, Any], entry: dict[str, Any] | None) -> str:
    """Which trial, how far and where it differs most (plain text)."""
    if not entry:
        return "-"
    order = [r["trial_id"] for r in report["trials"]]
    joints = list((entry["differs_most_in"]["joints"] or {}).items())[:3]
    where = ", ".join(f"{k.replace('_', ' ')} {100 * v:.0f}%" for k, v in joints)
    where = f"{where} of the difference" if where else "no joint in particular"
    index = 1 + order.index(entry["trial_id"])
    return f"trial {index} (likeness {entry['likeness']:.0f} of 100); differs most in {where}"


def _number(value: Any, digits: int) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _cells(row: dict[str, Any]) -> dict[str, Any]:
    m = row["metrics"]
    return {
        "backswing_s": row["tempo"]["backswing_s"],
        "downswing_s": row["tempo"]["downswing_s"],
        "tempo_ratio": row["tempo"]["ratio"],
        "backswing_height": m["backswing_height"]["value"],
        "lead_arm_angle": m["lead_arm_angle"]["value"],
        "spine_tilt_top": m["spine_tilt_top"]["value"],
        "likeness": row["likeness_to_reference"],
    }


def render_html(report: dict[str, Any], trial_url: str) -> str:
    """A self-contained HTML page of the report (plots embedded as data URLs)."""
    e = html.escape
    rows = []
    for i, row in enumerate(report["trials"], 1):
        link = e(trial_url.format(trial_id=row["trial_id"]))
        values = _cells(row)
        cells = "".join(
            f'<td data-field="{key}" data-label="{e(label)}">{_number(values[key], digits)}</td>'
            for key, label, digits in COLUMNS
        )
        head = f'<th><a href="{link}">trial {i}</a></th>'
        rows.append(f'<tr data-trial="{row["trial_id"]}">{head}{cells}</tr>')

    def spread(d: dict[str, Any], digits: int) -> str:
        return e(_spread_text(d, digits))

    def which(entry: dict[str, Any] | None) -> str:
        return e(_which(report, entry))

    count = _count(report)
    images = "".join(
        f'<figure><img alt="{name}" src="data:image/png;base64,{data}"></figure>'
        for name, data in report_plots(report).items()
    )
    consistency = report["consistency"]
    s = report["session"]
    return PAGE.substitute(
        title=e(f"{s['athlete']}: {s['name']}"),
        count=count,
        headers="".join(f"<th>{label}</th>" for _, label, _ in COLUMNS),
        rows="\n".join(rows),
        tempo_spread=spread(consistency["tempo_ratio"], 2),
        height_spread=spread(consistency["backswing_height"], 3),
        scale=e(LIKENESS_SCALE),
        most=which(report["most_like_reference"]),
        least=which(report["least_like_reference"]),
        images=images,
    )
