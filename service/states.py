"""The states of references, trials and jobs, and the kinds of job: one name for each.

They are string enums, stored as their values and equal to them, so rows, query filters and
JSON read the same as before; the schemas' enums come from here.
"""

from __future__ import annotations

from enum import StrEnum


class ReferenceStatus(StrEnum):
    """processing (key frames being proposed) -> labelling -> tracking -> ready, or failed."""

    PROCESSING = "processing"
    LABELLING = "labelling"
    TRACKING = "tracking"
    READY = "ready"
    FAILED = "failed"


class TrialStatus(StrEnum):
    """queued -> processing -> done, or failed."""

    QUEUED = "queued"
    PROCESSING = "processing"
    DONE = "done"
    FAILED = "failed"


class JobState(StrEnum):
    """queued -> running -> done, or failed (after its last attempt)."""

    QUEUED = "queued"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"


class JobKind(StrEnum):
    PROPOSE_KEYFRAMES = "propose_keyframes"
    TRACK_REFERENCE = "track_reference"
    ANALYSE_TRIAL = "analyse_trial"


#: A job still to finish.
UNFINISHED = (JobState.QUEUED, JobState.RUNNING)
#: A trial still to be analysed.
PENDING = (TrialStatus.QUEUED, TrialStatus.PROCESSING)
#: A reference at work: its key frames being proposed, or its own clip being tracked.
WORKING = (ReferenceStatus.PROCESSING, ReferenceStatus.TRACKING)
