"""Pace and hand-height plots as PNG files (matplotlib, no display needed)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Literal

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.transforms import Bbox

from .assess import Assessment


def plain(text: str) -> str:
    """``text`` drawn as typed: names are data, and a name such as ``$5 lesson $`` would
    otherwise be parsed as TeX by matplotlib (or fail). Per label, so it holds across threads."""
    return text.replace("$", r"\$")


_COLOURS = {"address": "#4c72b0", "top": "#dd8452", "impact": "#c44e52", "finish": "#55a868"}


#: The ``gid`` of the events' captions, which :func:`_unclash` places once the layout is done.
EVENT_CAPTION = "event-caption"


def _mark_events(axis: Axes, assessment: Assessment, fps: float) -> None:
    # Backed in white, to be legible where a curve passes behind.
    backing = {"facecolor": "white", "edgecolor": "none", "alpha": 0.75, "pad": 0.5}
    for name, frame in sorted(assessment.events.frames.items(), key=lambda item: item[1]):
        colour = _COLOURS.get(name, "grey")
        axis.axvline(frame / fps, color=colour, lw=1, ls="--")
        axis.text(frame / fps, 1.0, f" {name}", transform=axis.get_xaxis_transform(),
                  rotation=90, va="top", fontsize=8, color=colour, gid=EVENT_CAPTION,
                  bbox=backing)  # fmt: skip


def _unclash(figure: Figure, axis: Axes, gap: float = 6.0) -> None:
    """Move each event's caption down its line, below the captions before it that it would
    overlap or come within ``gap`` pixels of (events a few frames apart, such as impact and a
    finish soon after), and below the legend: each is read whole and apart, from left to
    right."""
    FigureCanvasAgg(figure)  # the canvas the extents are measured on, and the file drawn by
    to_axis = axis.transAxes.inverted()
    legend = axis.get_legend()
    placed: list[Bbox] = [] if legend is None else [legend.get_window_extent()]
    for caption in (t for t in axis.texts if t.get_gid() == EVENT_CAPTION):
        box = caption.get_window_extent()
        for other in sorted(placed, key=lambda b: -b.y1):
            beside = box.x0 < other.x1 + gap and other.x0 < box.x1 + gap
            if beside and box.y0 < other.y1 + gap and other.y0 < box.y1 + gap:
                top = other.y0 - gap
                caption.set_y(float(to_axis.transform((0.0, top))[1]))
                box = Bbox.from_extents(box.x0, top - box.height, box.x1, top)
        placed.append(box)


def write_plots(
    assessment: Assessment,
    fps: float,
    folder: str | os.PathLike[str],
    *,
    reference_fps: float | None = None,
    reference_name: str | None = None,
) -> list[Path]:
    """Write hand_height.png and pace.png into ``folder``; returns their paths.

    ``reference_name`` names the primary reference in the legends (default: its key in the
    assessment)."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    named = reference_name or assessment.reference
    t = np.arange(assessment.hand_height.size) / fps
    figure = Figure(figsize=(8, 4), dpi=110)
    axis = figure.add_subplot()
    axis.plot(t, assessment.hand_height, color="black", lw=2, label="trial")
    if assessment.reference_hand_height is not None and assessment.alignment is not None:
        # The reference's curve on the trial's clock, through the alignment (fig. 7.8 overlay).
        r = assessment.alignment.reference_time
        ref = np.interp(
            r, np.arange(assessment.reference_hand_height.size), assessment.reference_hand_height
        )
        axis.plot(t, ref, color="grey", lw=1.5, ls="-", alpha=0.8,
                  label=plain(f"reference {named} (aligned)"))  # fmt: skip
        rf = reference_fps or fps
        tr = np.arange(assessment.reference_hand_height.size) / rf
        axis.plot(tr, assessment.reference_hand_height, color="grey", lw=1, ls=":",
                  label=plain(f"reference {named} (own clock)"))  # fmt: skip
    _mark_events(axis, assessment, fps)
    axis.set_xlabel("trial time (s)")
    axis.set_ylabel("hands above body centre (body heights)")
    axis.set_title("Vertical motion of the hands relative to the body")
    written.append(_save(figure, axis, out / "hand_height.png", "lower right"))

    figure = Figure(figsize=(8, 4), dpi=110)
    axis = figure.add_subplot()
    drew = False
    if assessment.alignment is not None:
        rf = reference_fps or fps
        axis.plot(t, assessment.alignment.reference_time / rf, color="black", lw=2,
                  label="aligned reference time (DTW)")  # fmt: skip
        drew = True
    if assessment.keyframe_progress is not None:
        # Fig. 7.7: where in the reference each frame's matched key frame lies.
        share = axis.twinx()
        share.plot(t, assessment.keyframe_progress, ".", ms=4, color="#dd8452")
        share.set_ylabel("matched key frame (share of reference)", color="#dd8452")
        share.set_ylim(-0.05, 1.05)
        drew = True
    axis.plot(t, t, color="grey", lw=1, ls=":", label="same pace")
    _mark_events(axis, assessment, fps)
    axis.set_xlabel("trial time (s)")
    axis.set_ylabel("reference time (s)")
    axis.set_title("Pace against the reference" if drew else "Pace (no reference)")
    written.append(_save(figure, axis, out / "pace.png", "upper left"))
    return written


def _save(
    figure: Figure, axis: Axes, path: Path, legend: Literal["lower right", "upper left"]
) -> Path:
    axis.legend(loc=legend, fontsize=8)
    axis.grid(alpha=0.3)
    figure.tight_layout()
    _unclash(figure, axis)
    figure.savefig(path)
    return path
