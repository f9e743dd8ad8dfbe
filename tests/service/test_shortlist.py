"""The analysis job compares a trial in full only with its own reference and the nearest others."""

from __future__ import annotations

import uuid

import numpy as np

from coach_core.assess import similarity_features
from coach_core.events import detect_golf_events
from coach_core.synthetic import SwingParams, render_clip
from service.db import Database
from service.jobs import _nearest_references
from service.models import Coach, Reference
from service.settings import Settings


def swing_joints(top_angle: float) -> tuple[np.ndarray, float]:
    clip, _ = render_clip("golf", swing=SwingParams(top_angle=top_angle), fps=30.0, seed=0)
    return clip.joints, clip.fps


def test_the_nearest_references_by_stored_features_are_chosen(settings: Settings):
    database = Database(settings.database_url)
    angles = [120.0, 135.0, 150.0, 165.0, 178.0]
    with database.session_scope() as session:
        coach = Coach(name="Ann")
        session.add(coach)
        session.flush()
        ids = {}
        for angle in angles:
            joints, fps = swing_joints(angle)
            _, motion = similarity_features(joints, detect_golf_events(joints, fps))
            reference = Reference(
                coach_id=coach.id, name=f"top {angle}", status="ready", video_key="v",
                motion_features=motion.astype(np.complex64).tobytes(), top_features=b"",
            )  # fmt: skip
            session.add(reference)
            session.flush()
            ids[angle] = reference.id
        bare = Reference(coach_id=coach.id, name="no features", status="ready", video_key="v")
        pending = Reference(coach_id=coach.id, name="pending", status="labelling", video_key="v")
        session.add_all([bare, pending])
        session.flush()
        coach_id, bare_id, pending_id = coach.id, bare.id, pending.id
    trial, fps = swing_joints(152.0)
    primary = str(ids[120.0])
    with database.session_scope() as session:
        chosen = _nearest_references(session, coach_id, "golf", primary, trial, fps, 3)
        everything = _nearest_references(session, coach_id, "golf", primary, trial, fps, 50)
        no_swing = _nearest_references(
            session, coach_id, "golf", primary, np.repeat(trial[:1], 40, axis=0), fps, 50
        )
    database.engine.dispose()
    # The trial's own reference first, then the nearest in backswing height.
    assert chosen == [ids[120.0], ids[150.0], ids[165.0]]
    assert everything[:5] == [ids[120.0], ids[150.0], ids[165.0], ids[135.0], ids[178.0]]
    assert set(everything) == {*ids.values(), bare_id}
    assert pending_id not in everything
    # A trial with no swing to measure still gets references, the most recent ones.
    assert no_swing[0] == ids[120.0]
    assert set(no_swing) == {*ids.values(), bare_id}
    assert all(isinstance(i, uuid.UUID) for i in chosen)
