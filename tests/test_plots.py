import dataclasses
from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from coach_core.assess import Motion, assess
from coach_core.events import SwingEvents
from coach_core.plots import EVENT_CAPTION, _mark_events, _unclash, write_plots

from .conftest import Rendered


def _boxes(figure: Figure) -> list:
    FigureCanvasAgg(figure)
    axis = figure.axes[0]
    captions = [t for t in axis.texts if t.get_gid() == EVENT_CAPTION]
    return [t.get_window_extent() for t in captions] + [axis.get_legend().get_window_extent()]


def _apart(boxes: list) -> bool:
    return not any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1 :])


@pytest.mark.parametrize("frames", [(10.0, 40.0, 50.0, 51.0), (1.0, 2.0, 50.0, 80.0)])
def test_event_captions_close_together_are_placed_apart(
    trial_clip: Rendered, frames: tuple[float, ...], tmp_path: Path
):
    fps = trial_clip.clip.fps
    assessment = assess(Motion(trial_clip.clip.joints, fps))
    names = ("address", "top", "impact", "finish")
    crowded = dataclasses.replace(
        assessment, events=SwingEvents(dict(zip(names, frames, strict=True)), fps)
    )
    figure = Figure(figsize=(8, 4), dpi=110)
    axis = figure.add_subplot()
    t = np.arange(crowded.hand_height.size) / fps
    axis.plot(t, crowded.hand_height, label="trial")
    _mark_events(axis, crowded, fps)
    axis.legend(loc="upper left", fontsize=8)
    figure.tight_layout()
    # Events a frame apart (or at the clip's start, under the legend) overlap as drawn...
    assert not _apart(_boxes(figure))
    _unclash(figure, axis)
    # ... and are read apart once placed, each still beside its own line, inside the plot.
    boxes = _boxes(figure)
    assert _apart(boxes)
    inside = axis.get_window_extent()
    for box, frame in zip(boxes[:-1], frames, strict=True):
        line = axis.transData.transform((frame / fps, 0.0))[0]
        assert box.x0 == pytest.approx(line, abs=3.0)
        assert inside.y0 <= box.y0
        assert box.y1 <= inside.y1
    # The files are written the same way.
    assert [p.name for p in write_plots(crowded, fps, tmp_path)] == ["hand_height.png", "pace.png"]
