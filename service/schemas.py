"""Pydantic schemas of the HTTP API (separate from the ORM models)."""

from __future__ import annotations

import uuid
from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field

from .states import JobKind, JobState, ReferenceStatus, TrialStatus


def _printable(value: str) -> str:
    """Names are text a person typed: no NUL or other control characters (tabs aside)."""
    bad = next((c for c in value if (ord(c) < 32 and c != "\t") or ord(c) == 127), None)
    if bad is not None:
        raise ValueError(f"must not contain control characters (found U+{ord(bad):04X})")
    if not value.strip():
        raise ValueError("must not be blank")
    return value


#: A name: 1 to 200 printable characters.
Name = Annotated[str, Field(min_length=1, max_length=200), AfterValidator(_printable)]


class Problem(BaseModel):
    type: str = Field(examples=["/problems/invalid"])
    title: str = Field(examples=["Invalid input"])
    status: int = Field(examples=[422])
    detail: str = Field(examples=["unknown joint 'nose'"])
    field: str | None = Field(None, examples=["keyframes.12.nose"])


class CoachIn(BaseModel):
    name: Name = Field(examples=["Ann Coach"])


class CoachOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: uuid.UUID
    name: str
    created_at: datetime


class NewCoachOut(BaseModel):
    coach: CoachOut
    api_key: str = Field(description="Shown once; only its hash is stored.")


class ApiKeyOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    prefix: str = Field(description="The key's first characters: how to tell keys apart.")
    created_at: datetime
    revoked_at: datetime | None


class NewApiKeyOut(BaseModel):
    key: ApiKeyOut
    api_key: str = Field(description="Shown once; only its hash is stored.")


class AthleteIn(BaseModel):
    name: Name = Field(examples=["Sam"])
    handed: Literal["right", "left"] | None = None


class AthleteOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: uuid.UUID
    name: str
    handed: str | None
    created_at: datetime


class MetricRangeOut(BaseModel):
    label: str = Field(description='The measure in words, e.g. "Spine tilt at the top".')
    unit: str
    trials: int = Field(description="Trials in which it was measured (a value, not a reason).")
    min: float | None
    max: float | None
    median: float | None


class AthleteMetricsOut(BaseModel):
    athlete_id: uuid.UUID
    trials: int = Field(description="Analysed trials looked at: the athlete's latest, at most 100.")
    metrics: dict[str, MetricRangeOut] = Field(description="Per measure, by its name in results.")


class SessionIn(BaseModel):
    athlete_id: uuid.UUID
    name: Name = Field(examples=["Tuesday range"])


class SessionOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: uuid.UUID
    athlete_id: uuid.UUID
    name: str
    created_at: datetime


class JobOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: uuid.UUID
    kind: JobKind
    target_id: uuid.UUID
    state: JobState
    progress_done: int
    progress_total: int
    attempts: int
    error: str | None
    url: str | None = None


class KeyFrameOut(BaseModel):
    frame: int
    thumbnail_url: str
    labelled: bool


class ReferenceOut(BaseModel):
    id: uuid.UUID
    name: str
    motion: str
    status: ReferenceStatus
    fps: float | None
    width: int | None
    height: int | None
    n_frames: int | None
    keyframe_budget: int | None = Field(
        None, description="Key frames proposed by covering the poses; null: threshold rule."
    )
    keyframes: list[KeyFrameOut]
    events: dict[str, float] | None
    labels: dict[str, Any] | None = None
    error: str | None
    created_at: datetime


class LabelsIn(BaseModel):
    keyframes: dict[str, dict[str, list[float] | None]] = Field(
        examples=[{"12": {"head": [180.5, 96.0], "neck": [182.0, 130.5], "left_wrist": None}}],
        description="Per key frame, joint name to [x, y] (full-resolution pixels) or null.",
    )
    events: dict[str, float] | None = Field(None, examples=[{"top": 121, "impact": 143}])


class LabelsPatch(BaseModel):
    keyframes: dict[str, dict[str, list[float] | None] | None] = Field(
        default_factory=dict,
        examples=[{"12": {"head": [180.5, 96.0], "neck": [182.0, 130.5], "left_wrist": None}}],
        description="Per key frame to change, joint name to [x, y] (full-resolution pixels) "
        "or null, replacing that frame's labels whole; null for the frame unlabels it.",
    )
    events: dict[str, float | None] | None = Field(
        None,
        examples=[{"top": 121, "finish": None}],
        description="Events to set, by name; null removes one.",
    )


class KeyFrameIn(BaseModel):
    frame: int = Field(ge=0, examples=[121], description="Frame of the reference's video.")


class ProposedPoint(BaseModel):
    x: float
    y: float
    confidence: float = Field(ge=0, le=1, description="The tracker's trust in the point.")
    carried: bool = Field(
        False,
        description="Followed by optical flow from the labelled key frame nearest in time, "
        "rather than transferred from the source by silhouette matching.",
    )


class KeyFrameProposal(BaseModel):
    source: int = Field(description="The labelled key frame the joints were tracked from.")
    origin: str = Field(
        description='"this" reference, or the id of the earlier reference the source is of.'
    )
    joints: dict[str, ProposedPoint | None] = Field(
        description="Joint name to its proposed point (full-resolution pixels), null if hidden."
    )


class LabelProposalsOut(BaseModel):
    order: list[int] = Field(description="Key frames not labelled yet, in the order to show.")
    keyframes: dict[str, KeyFrameProposal] = Field(
        description="Per key frame not labelled yet; empty until one key frame is labelled."
    )


class Accepted(BaseModel):
    job: JobOut | None


class ReferenceAccepted(Accepted):
    reference: ReferenceOut


class _Document(BaseModel):
    """Part of a stored results document: the fields below are typed, and a field a later
    version adds is kept."""

    model_config = ConfigDict(extra="allow")


class SwingOut(_Document):
    start: int
    end: int
    top: int
    impact: int
    top_s: float | None = None
    impact_s: float | None = None
    analysed: bool = Field(False, description="The swing the events, tempo and measures are of.")


class EventsOut(_Document):
    method: str = Field(description="How the events were found (hands, hands and picture, ...).")
    frames: dict[str, float | None] = Field(
        description="address, top, impact, finish: sub-frame indices of the clip."
    )
    shown: dict[str, int | None] | None = Field(
        None,
        description="The clip's frame nearest each event (0-based, in decoded order): the one "
        "shown as that event, as GolfDB marks events.",
    )
    seconds: dict[str, float | None] = Field(
        description="The sub-frame times, in seconds from the start."
    )
    top_pause_s: float | None = Field(None, description="How long the hands rest at the top.")


class TempoOut(_Document):
    backswing_s: float | None
    downswing_s: float | None
    ratio: float | None = Field(description="Backswing over downswing time (3:1 is classic).")


class ViewOut(_Document):
    view: str = Field(description='"face-on", "down-the-line" or "other".')
    view_confidence: float | None = None
    handed: str = Field(description='"right" or "left".')
    handed_confidence: float | None = None
    mismatch: str | None = Field(None, description="When trial and reference views differ.")


class MeasureOut(_Document):
    value: float | None = Field(description="None when it cannot be measured: see reason.")
    unit: str
    confidence: float | None = None
    event: str = Field(description="The event it is measured at.")
    reason: str | None = Field(None, description="Why there is no value, in words.")
    doubt: str | None = Field(None, description="Why the confidence is low, in words.")
    label: str = Field("", description='The measure in words, e.g. "Lead arm at the top".')
    description: str = ""
    reference: float | None = Field(None, description="The same measure on the reference.")


class PaceOut(_Document):
    reference: str | None = Field(description="The reference the pace is measured against.")
    hand_height: list[float | None] = Field(
        description=(
            "Per frame, the hands above the body's centre, in body heights; null where no "
            "joint was measured (nothing in the frame was tracked)."
        )
    )
    keyframe_progress: list[float | None] | None = Field(
        None, description="Per frame, where in the reference its matched key frame lies (0-1)."
    )
    reference_time: list[float | None] | None = Field(
        None, description="Per frame, the reference frame aligned with it (DTW)."
    )
    phase_speed: dict[str, float | None] = Field(
        default_factory=dict, description="Per phase, the trial's pace against the reference's."
    )


_LIKENESS = (
    "The distance on a 0-100 scale: 100 for the same shape; 85 when the joints lie 15% of the "
    "pose's size from the reference's (root mean square, after eq. 6.1's best similarity fit)."
)


class RankedOut(_Document):
    reference: str
    distance: float | None
    likeness: float | None = Field(None, description=_LIKENESS)


class SimilarityOut(_Document):
    measure: str
    ranking: list[RankedOut] = Field(description="References, nearest first.")
    rank: int = Field(
        description="1 when the trial is nearer its nearest reference than any other."
    )
    joints: dict[str, float | None] = Field(description="Joints that differed most, share of it.")
    phases: dict[str, float | None] = Field(description="Share of the difference by phase.")


class AssessmentOut(_Document):
    swings: list[SwingOut] = Field(default_factory=list)
    warnings: list[str] = Field(default_factory=list)
    events: EventsOut
    tempo: TempoOut
    view: ViewOut
    metrics: dict[str, MeasureOut]
    pace: PaceOut
    similarity: SimilarityOut | None = None
    top_similarity: SimilarityOut | None = None


class TrackingOut(_Document):
    frames: int
    fps: float
    measured_share: float = Field(description="Share of joints measured; the rest were filled.")


class TrialResultsOut(_Document):
    tracking: TrackingOut | None = None
    assessment: AssessmentOut | None = None
    assessment_error: str | None = Field(
        None, description="Why there is no assessment (a clip without a full swing, say)."
    )
    warnings: list[str] = Field(default_factory=list)
    reference_names: dict[str, str] = Field(
        default_factory=dict, description="The references compared with, by id."
    )
    plots: list[str] = Field(default_factory=list, description="Under /v1/trials/{id}/plots/.")
    videos: list[str] = Field(default_factory=list, description="Under /v1/trials/{id}/videos/.")


class JointsOut(_Document):
    """The tracked joints of a trial, per frame (``coach track`` writes the same document)."""

    fps: float
    size: list[int] = Field(description="Width and height of the video, pixels.")
    joint_names: list[str] = Field(description="The order of the joints in each frame.")
    n_frames: int
    joints: list[list[list[float | None]]] = Field(
        description="Per frame, per joint, [x, y] in full-resolution pixels."
    )
    confidence: list[list[float | None]] = Field(description="Per frame and joint, 0 to 1.")
    undecidable: list[list[int]] = Field(
        description="Per frame and joint, 1 where the silhouette could not tell the point "
        "(thesis 2.5) and it was filled from the frames around it."
    )
    keyframe: list[int] = Field(
        description="Per frame, the reference key frame it matched; -1 where none matched."
    )
    keyframe_distance: list[float | None] = Field(description="Per frame, the match's distance.")
    silhouette_quality: list[float | None] = Field(description="Per frame, 0 to 1.")
    times: list[float] | None = Field(
        description="Per frame, seconds from the stream's timestamps; null at a constant rate."
    )
    warnings: list[str]
    camera_shift: list[list[float]] | None = Field(
        description="Per frame, the camera's drift [dx, dy] that was undone, pixels."
    )
    repeated_frames: list[int] | None = Field(
        description="Frames that repeat the one before (slowed playback, rate conversion)."
    )
    motion: list[float] | None = Field(
        description="Per frame, the share of changed pixels around the athlete."
    )
    club_motion: list[float] | None = Field(
        description="Per frame, the same outside the body's box, where the club is at the top."
    )
    lagged_motion: dict[str, list[float]] | None = Field(
        None,
        description="Per lag in frames (2, 4, 8, 16), per frame, the share of pixels around "
        "the athlete changed from that many frames before: slow motion's evidence.",
    )
    reference_frames: int | None = Field(
        None, description="Frames of the reference it was tracked against."
    )
    events: dict[str, float] | None = Field(
        None, description="A coach's event marks (frames), on a reference's own joints."
    )


class TrialSummaryOut(BaseModel):
    """A trial in a list: its results are read one trial at a time."""

    model_config = ConfigDict(from_attributes=True)
    id: uuid.UUID
    athlete_id: uuid.UUID
    session_id: uuid.UUID | None
    reference_id: uuid.UUID
    status: TrialStatus
    error: str | None
    created_at: datetime


class TrialOut(TrialSummaryOut):
    results: TrialResultsOut | None


class TrialAccepted(Accepted):
    trial: TrialOut


class ReanalyseIn(BaseModel):
    reference_id: uuid.UUID


#: Items one comparison may hold: its matrices grow with the square of their number.
MAX_COMPARED = 50


def _distinct(ids: list[uuid.UUID]) -> list[uuid.UUID]:
    seen = set()
    for item in ids:
        if item in seen:
            raise ValueError(f"lists {item} twice")
        seen.add(item)
    return ids


Compared = Annotated[list[uuid.UUID], Field(max_length=MAX_COMPARED), AfterValidator(_distinct)]


class ComparisonIn(BaseModel):
    trial_ids: Compared = Field(default_factory=list)
    reference_ids: Compared = Field(default_factory=list)
    pose: Literal["top", "motion"] = "top"


class ComparisonOut(BaseModel):
    items: list[str] = Field(
        description='"trial:<id>" and "reference:<id>", in the order of the matrices\' rows.'
    )
    pose: Literal["top", "motion"]
    dissimilarity: list[list[float]] = Field(
        description="Eq. 6.1 between every two items: 0 for the same shape, up to 1."
    )
    order_type_distance: list[list[float]] = Field(
        description="The qualitative distance (5.5): the share of point triples whose order "
        "type differs."
    )
    mds: list[list[float]] = Field(description="2-D coordinates of the items (classical MDS).")
    rank_inconsistency: float = Field(
        description="Eq. 6.2: the share of pairs of pairs the two measures order differently."
    )


class SimilarReference(BaseModel):
    reference_id: uuid.UUID
    name: str
    distance: float = Field(description="Eq. 6.1 between the trial and the reference.")
    likeness: float = Field(description=_LIKENESS)


class SimilarReferencesOut(BaseModel):
    measure: Literal["procrustes"] = "procrustes"
    pose: Literal["top", "motion"]
    rank: int | None = Field(
        description="Where the trial would rank among the stored references around the nearest "
        "one (1: nearer to it than any other stored reference); null with none stored."
    )
    searched: int = Field(0, description="Stored references searched.")
    references: list[SimilarReference] = Field(description="Nearest first.")


class UploadIn(BaseModel):
    length: int = Field(ge=1, description="The whole video's size in bytes.")
    content_type: str = Field(
        "video/mp4", max_length=100, description="The video's type: video/mp4, video/quicktime..."
    )


class UploadOut(BaseModel):
    id: uuid.UUID
    length: int
    offset: int = Field(description="Bytes received so far: send the next piece from here.")
    complete: bool
    content_type: str
    created_at: datetime
    expires_at: datetime = Field(description="Unused until then, the upload is removed.")
    url: str


class SpreadOut(_Document):
    mean: float | None
    std: float | None
    min: float | None
    max: float | None


class ReportSessionOut(_Document):
    id: uuid.UUID
    name: str
    athlete: str = Field(description="The athlete's name.")


class ReportMeasureOut(_Document):
    value: float | None = Field(description="None when it cannot be measured: see reason.")
    confidence: float | None = None
    unit: str | None = None
    reason: str | None = None


class DiffersOut(_Document):
    joints: dict[str, float | None] | None = Field(
        None, description="Joints that differed most from the reference, share of the difference."
    )
    phases: dict[str, float | None] | None = Field(
        None, description="The same by phase of the swing."
    )


class ReportTrialOut(_Document):
    trial_id: uuid.UUID
    created_at: datetime
    reference_id: uuid.UUID
    events_s: dict[str, float] = Field(description="Each event's time in the clip, seconds.")
    tempo: TempoOut
    metrics: dict[str, ReportMeasureOut]
    distance_to_reference: float | None = Field(description="Eq. 6.1, whole motion.")
    likeness_to_reference: float | None = Field(None, description=_LIKENESS)
    differs_most_in: DiffersOut
    view: ViewOut


class ExtremeOut(_Document):
    trial_id: uuid.UUID
    distance: float
    likeness: float | None = Field(None, description=_LIKENESS)
    differs_most_in: DiffersOut


class ConsistencyOut(_Document):
    tempo_ratio: SpreadOut
    backswing_height: SpreadOut


class MapOut(_Document):
    items: list[str] = Field(description='"trial N" and "reference <name>", in row order.')
    coordinates: list[list[float]] = Field(
        description="2-D classical MDS of the poses' distances (no unit: only distances count)."
    )


class SessionReportOut(_Document):
    session: ReportSessionOut
    trials: list[ReportTrialOut] = Field(description="The analysed trials, oldest first.")
    pending: list[uuid.UUID] = Field(description="Trials of the session not analysed yet.")
    consistency: ConsistencyOut
    most_like_reference: ExtremeOut | None
    least_like_reference: ExtremeOut | None
    mds_backswing_tops: MapOut | None = Field(
        description="The backswing tops of the trials and references mapped (3 or more)."
    )


class ReadyOut(BaseModel):
    status: Literal["ready", "not ready"]
    checks: dict[str, str] = Field(
        description='Per check (database, storage, workers): "ok", or what is wrong.'
    )
