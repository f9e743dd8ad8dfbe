"""Use cases of the service. No FastAPI here: inputs are plain values and streams."""

from __future__ import annotations

import hashlib
import json
import secrets
import uuid
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from coach_core.errors import CoachError, LabelError
from coach_core.labelling import labelling_order, propose_labels
from coach_core.reference import add_keyframe as add_keyframe_to
from coach_core.reference import keyframe_of, load_reference, parse_labels, save_reference
from coach_core.reference import remove_keyframe as remove_keyframe_from
from coach_core.similarity import (
    classical_mds,
    dissimilarity_matrix,
    likeness,
    order_type_distance,
    pose_dissimilarity,
    rank_inconsistency,
    vector_dissimilarities,
)
from coach_core.skeleton import JOINT_NAMES
from coach_core.video import VideoInfo, iter_frames, probe_video

from . import repository as repo
from .errors import BadVideo, Conflict, Forbidden, Invalid, NotFound, TooLarge, UnsupportedMedia
from .models import ApiKey, Athlete, Coach, Job, PracticeSession, Reference, Trial, now
from .settings import Settings
from .states import PENDING, JobKind, JobState, ReferenceStatus, TrialStatus
from .storage import Storage, StorageError, owned_folder

VIDEO_TYPES = ("video/", "application/octet-stream")
IMAGE_TYPES = ("image/png", "image/jpeg", "application/octet-stream")


def digest(key: str) -> str:
    return hashlib.sha256(key.encode()).hexdigest()


@dataclass(frozen=True)
class NewCoach:
    coach: Coach
    api_key: str


def create_coach(
    session: Session, settings: Settings, name: str, admin_token: str | None
) -> NewCoach:
    if settings.admin_token is not None and not secrets.compare_digest(
        (admin_token or "").encode(), settings.admin_token.encode()
    ):
        raise Forbidden("creating coaches needs the X-Admin-Token of this service")
    coach = repo.add(session, Coach(name=name))
    key = issue_key(session, coach)
    return NewCoach(coach, key)


#: Characters of a key kept in the clear (as its prefix) to tell a coach's keys apart.
KEY_PREFIX_LENGTH = 10


def issue_key(session: Session, coach: Coach) -> str:
    key = "vc_" + secrets.token_urlsafe(32)
    prefix = key[:KEY_PREFIX_LENGTH]
    repo.add(session, ApiKey(coach_id=coach.id, prefix=prefix, digest=digest(key)))
    return key


def authenticate(session: Session, key: str | None) -> Coach:
    from .errors import Unauthorised

    if not key:
        raise Unauthorised("send the coach's API key as 'Authorization: Bearer <key>'")
    coach = repo.coach_by_key_digest(session, digest(key))
    if coach is None:
        raise Unauthorised("unknown or revoked API key")
    return coach


def get_owned(
    session: Session, model: type[repo.OwnedT], coach: Coach, row_id: uuid.UUID, what: str
) -> repo.OwnedT:
    row = repo.owned(session, model, coach.id, row_id)
    if row is None:
        raise NotFound(f"no {what} {row_id}", field=f"{what}_id")
    return row


def create_athlete(session: Session, coach: Coach, name: str, handed: str | None) -> Athlete:
    return repo.add(session, Athlete(coach_id=coach.id, name=name, handed=handed))


#: Trials an athlete's range of a measure is taken over: the latest this many.
RANGE_TRIALS = 100


def athlete_metrics(session: Session, coach: Coach, athlete_id: uuid.UUID) -> dict[str, Any]:
    """The range of each measure over the athlete's latest analysed trials."""
    get_owned(session, Athlete, coach, athlete_id, "athlete")
    results = repo.latest_results(session, coach.id, athlete_id, RANGE_TRIALS)
    values: dict[str, list[float]] = {}
    about: dict[str, dict[str, Any]] = {}
    for result in results:
        metrics = ((result.get("assessment") or {}).get("metrics")) or {}
        for name, metric in metrics.items():
            about.setdefault(name, metric)
            if isinstance(metric.get("value"), int | float):
                values.setdefault(name, []).append(float(metric["value"]))
    out = {}
    for name, metric in about.items():
        seen = values.get(name, [])
        out[name] = {
            "label": metric.get("label") or name.replace("_", " "),
            "unit": metric.get("unit") or "",
            "trials": len(seen),
            "min": min(seen) if seen else None,
            "max": max(seen) if seen else None,
            "median": float(np.median(seen)) if seen else None,
        }
    return {"athlete_id": athlete_id, "trials": len(results), "metrics": out}


def create_session(
    session: Session, coach: Coach, athlete_id: uuid.UUID, name: str
) -> PracticeSession:
    get_owned(session, Athlete, coach, athlete_id, "athlete")
    return repo.add(session, PracticeSession(coach_id=coach.id, athlete_id=athlete_id, name=name))


# --- uploads ---------------------------------------------------------------------------------


def check_type(content_type: str | None, allowed: tuple[str, ...], field: str) -> None:
    kind = (content_type or "").split(";")[0].strip().lower()
    if not any(kind.startswith(a) for a in allowed):
        raise UnsupportedMedia(
            f"{field} has content type {kind or 'none'!r}; allowed: {', '.join(allowed)}",
            field=field,
        )


def sniff(head: bytes) -> str | None:
    """The container or image format the first bytes of a file show, or None."""
    if head[4:8] in (b"ftyp", b"moov", b"mdat", b"wide", b"free", b"skip"):
        return "mp4"
    if head[:4] == b"RIFF" and head[8:12] == b"AVI ":
        return "avi"
    if head[:4] == b"\x1a\x45\xdf\xa3":
        return "mkv"
    if head[:8] == b"\x89PNG\r\n\x1a\n":
        return "png"
    if head[:3] == b"\xff\xd8\xff":
        return "jpeg"
    return None


def image_size(path: Path) -> tuple[int, int] | None:
    """(width, height) read from a PNG or JPEG header without decoding the image."""
    with path.open("rb") as handle:
        head = handle.read(32)
        if sniff(head) == "png" and head[12:16] == b"IHDR":
            return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
        if sniff(head) != "jpeg":
            return None
        handle.seek(2)
        while marker := handle.read(4):
            if len(marker) < 4 or marker[0] != 0xFF:
                return None
            kind, length = marker[1], int.from_bytes(marker[2:4], "big")
            if 0xC0 <= kind <= 0xCF and kind not in (0xC4, 0xC8, 0xCC):  # start of frame
                frame = handle.read(5)
                return int.from_bytes(frame[3:5], "big"), int.from_bytes(frame[1:3], "big")
            handle.seek(length - 2, 1)
    return None


def store_video(
    storage: Storage,
    settings: Settings,
    key: str,
    chunks: Iterable[bytes],
    content_type: str | None,
) -> VideoInfo:
    """Stream an upload to ``key`` if it is a usable video: its bytes are sniffed and its header
    probed in the temporary file, before it is moved into place (and sent to an object store);
    nothing is left on failure."""
    check_type(content_type, VIDEO_TYPES, "video")
    probed: list[VideoInfo] = []

    def usable(path: Path) -> None:
        with path.open("rb") as handle:
            found = sniff(handle.read(16))
        if found not in ("mp4", "avi", "mkv"):
            raise UnsupportedMedia(
                "video is not an MP4, MOV, AVI or MKV file"
                + (f" (its bytes are a {found.upper()} image)" if found else ""),
                field="video",
            )
        try:
            probed.append(
                probe_video(
                    path,
                    max_duration_s=settings.max_video_seconds,
                    max_pixels=settings.max_video_pixels,
                    max_frames=settings.max_video_frames,
                )
            )
        except CoachError as error:
            # Named as the client sent it, not as the temporary file it is checked in.
            message = error.message.replace(path.name, key.rsplit("/", 1)[-1])
            raise BadVideo(message, field="video") from None

    try:
        storage.write_stream(key, chunks, limit=settings.max_upload_bytes, verify=usable)
    except StorageError:
        raise TooLarge(
            f"video is larger than the limit of {settings.max_upload_bytes} bytes", field="video"
        ) from None
    return probed[0]


def store_image(
    storage: Storage, settings: Settings, key: str, chunks: Iterable[bytes],
    content_type: str | None,
) -> None:  # fmt: skip
    """Stream an image upload to ``key``; its size is read from its header and checked before
    it is decoded (a small file can decode to gigabytes), all before it is moved into place."""
    import cv2

    check_type(content_type, IMAGE_TYPES, "background")

    def usable(path: Path) -> None:
        size = image_size(path)
        if size is None:
            raise Invalid("background is not a PNG or JPEG image", field="background")
        if size[0] * size[1] > settings.max_video_pixels or min(size) < 1:
            raise Invalid(
                f"background is {size[0]}x{size[1]}; the limit is "
                f"{settings.max_video_pixels} pixels",
                field="background",
            )
        if cv2.imread(str(path), cv2.IMREAD_COLOR) is None:
            raise Invalid("background is not a readable PNG or JPEG image", field="background")

    storage.write_stream(key, chunks, limit=50 * 1024 * 1024, verify=usable)


def create_reference(
    session: Session,
    storage: Storage,
    settings: Settings,
    coach: Coach,
    *,
    name: str,
    motion: str,
    video: Iterable[bytes],
    video_type: str | None,
    background: Iterable[bytes] | None = None,
    background_type: str | None = None,
    keyframe_budget: int | None = None,
) -> tuple[Reference, Job]:
    reference_id = uuid.uuid4()
    base = f"coaches/{coach.id}/references/{reference_id}"
    written: list[str] = []
    try:
        info = store_video(storage, settings, f"{base}/video.mp4", video, video_type)
        written.append(f"{base}/video.mp4")
        background_key = None
        if background is not None:
            background_key = f"{base}/background.png"
            store_image(storage, settings, background_key, background, background_type)
            written.append(background_key)
        reference = repo.add(
            session,
            Reference(
                id=reference_id, coach_id=coach.id, name=name, motion=motion,
                video_key=f"{base}/video.mp4", background_key=background_key,
                folder_key=f"{base}/model", fps=info.fps, width=info.width,
                height=info.height, n_frames=info.n_frames, keyframe_budget=keyframe_budget,
            ),
        )  # fmt: skip
        job = repo.add(
            session, Job(coach_id=coach.id, kind=JobKind.PROPOSE_KEYFRAMES, target_id=reference.id)
        )
    except BaseException:
        session.rollback()
        for key in written:
            storage.delete(key)
        storage.delete(base)
        raise
    return reference, job


def set_labels(
    session: Session, coach: Coach, reference_id: uuid.UUID, document: dict[str, Any],
    *, merge: bool = False,
) -> tuple[Reference, Job]:  # fmt: skip
    """The reference's labels set to ``document``'s (its key frames' joints and events); with
    ``merge``, the key frames and events it names replace theirs (null for none), and the
    others are kept."""
    reference = get_owned(session, Reference, coach, reference_id, "reference")
    if merge:  # merged with the labels as stored, with no other merge between
        repo.hold_reference(session, reference)
    proposed = _editable(reference)
    given = _by_frame(document.get("keyframes") or {}, proposed.keyframes)
    if merge:  # a frame named replaces its labels whole, an event its frame; null removes one
        frames = {**_labelled_frames(reference), **given}
        events = {**(reference.events or {}), **(document.get("events") or {})}
        document = {
            "keyframes": {k: v for k, v in frames.items() if v is not None},
            "events": {k: v for k, v in events.items() if v is not None},
        }
    else:
        document = {**document, "keyframes": given}
    try:
        parse_labels(
            {"keyframes": document.get("keyframes")},
            size=proposed.size,
            keyframes=proposed.keyframes,
        )
    except LabelError as error:
        raise Invalid(error.message, field=error.field) from None
    events = document.get("events") or {}
    for name, frame in events.items():
        if not isinstance(frame, int | float) or not 0 <= frame <= proposed.n_frames - 1:
            raise Invalid(
                f"event {name!r} must be a frame number in the clip", field=f"events.{name}"
            )
    labelled = document.get("keyframes") or {}
    missing = [k for k in proposed.keyframes if str(k) not in labelled]
    reference.labels = {"keyframes": labelled}
    reference.events = {k: float(v) for k, v in events.items()} or None
    if missing:
        reference.status = ReferenceStatus.LABELLING
        session.flush()
        return reference, None  # type: ignore[return-value]
    reference.status = ReferenceStatus.TRACKING
    session.flush()
    job = repo.add(
        session, Job(coach_id=coach.id, kind=JobKind.TRACK_REFERENCE, target_id=reference.id)
    )
    return reference, job


def _by_frame(frames: dict[str, Any], keyframes: list[int]) -> dict[str, Any]:
    """``frames`` keyed by frame number as stored ("12" for "012"), each checked to be one of
    the ``keyframes``."""
    try:
        return {str(keyframe_of(key, keyframes)): value for key, value in frames.items()}
    except LabelError as error:
        raise Invalid(error.message, field=error.field) from None


def _labelled_frames(reference: Reference) -> dict[str, Any]:
    return dict(((reference.labels or {}).get("keyframes") or {}).items())


@dataclass(frozen=True)
class _Proposed:
    """What a reference whose key frames are proposed has: its folder, size and key frames."""

    folder_key: str
    size: tuple[int, int]
    n_frames: int
    keyframes: list[int]


def _editable(reference: Reference) -> _Proposed:
    if reference.status == ReferenceStatus.TRACKING:
        raise Conflict(
            f"reference {reference.id} is being tracked with its labels; wait until it is ready"
        )
    if (
        reference.status
        not in (ReferenceStatus.LABELLING, ReferenceStatus.READY, ReferenceStatus.FAILED)
        or not reference.keyframes
        or reference.folder_key is None
        or reference.width is None
        or reference.height is None
        or reference.n_frames is None
    ):
        raise Conflict(
            f"reference {reference.id} is {reference.status}: its key frames are not proposed yet"
        )
    return _Proposed(
        reference.folder_key,
        (reference.width, reference.height),
        reference.n_frames,
        list(reference.keyframes),
    )


def _after_keyframes_changed(session: Session, coach: Coach, reference: Reference) -> Job | None:
    """Labelling again while a key frame lacks labels; tracking again once all have them."""
    labelled = _labelled_frames(reference)
    if any(str(k) not in labelled for k in reference.keyframes or []):
        reference.status = ReferenceStatus.LABELLING
        session.flush()
        return None
    reference.status = ReferenceStatus.TRACKING
    session.flush()
    return repo.add(
        session, Job(coach_id=coach.id, kind=JobKind.TRACK_REFERENCE, target_id=reference.id)
    )


def add_keyframe(
    session: Session,
    storage: Storage,
    coach: Coach,
    reference_id: uuid.UUID,
    frame: int,
) -> Reference:
    """Make ``frame`` of the reference's video a key frame, to be labelled."""
    reference = get_owned(session, Reference, coach, reference_id, "reference")
    proposed = _editable(reference)
    if frame in proposed.keyframes:
        return reference
    last = proposed.n_frames - 1
    if not 0 <= frame <= last:
        raise Invalid(f"frame {frame} is not in the clip (frames 0 to {last})", field="frame")
    image = next(iter_frames(storage.path(reference.video_key), only=[frame]), None)
    if image is None:
        raise Invalid(f"frame {frame} does not decode", field="frame")
    folder = storage.path(proposed.folder_key)
    try:
        model = add_keyframe_to(load_reference(folder, labels={"keyframes": {}}), frame, image)
    except CoachError as error:
        raise Invalid(error.message, field=error.field) from None
    save_reference(model, folder)
    write_thumbnail(folder, frame, image)
    storage.publish(proposed.folder_key)
    reference.keyframes = sorted({*proposed.keyframes, frame})
    _after_keyframes_changed(session, coach, reference)
    return reference


def remove_keyframe(
    session: Session, storage: Storage, coach: Coach, reference_id: uuid.UUID, frame: int
) -> tuple[Reference, Job | None]:
    """Drop key frame ``frame`` and its labels; track again when every other one is labelled."""
    reference = get_owned(session, Reference, coach, reference_id, "reference")
    proposed = _editable(reference)
    if frame not in proposed.keyframes:
        raise NotFound(
            f"frame {frame} is not a key frame of reference {reference_id}", field="frame"
        )
    folder = storage.path(proposed.folder_key)
    try:
        model = remove_keyframe_from(load_reference(folder, labels={"keyframes": {}}), frame)
    except CoachError as error:
        raise Invalid(error.message, field=error.field) from None
    save_reference(model, folder)
    storage.publish(proposed.folder_key)
    reference.keyframes = [k for k in proposed.keyframes if k != frame]
    labelled = _labelled_frames(reference)
    labelled.pop(str(frame), None)
    reference.labels = {"keyframes": labelled}
    if reference.events:
        reference.events = {k: v for k, v in reference.events.items() if v != frame} or None
    job = _after_keyframes_changed(session, coach, reference)
    return reference, job


def label_proposals(
    session: Session, storage: Storage, coach: Coach, reference_id: uuid.UUID
) -> dict[str, Any]:
    """Joints proposed for every key frame not labelled yet, from the labelled ones and from
    the coach's earlier references of the same motion filmed at the same size."""
    reference = get_owned(session, Reference, coach, reference_id, "reference")
    if (
        reference.status == ReferenceStatus.TRACKING
    ):  # every key frame labelled: nothing left to propose
        return {"order": [], "keyframes": {}}
    proposed = _editable(reference)
    labelled = _labelled_frames(reference)
    model = load_reference(storage.path(proposed.folder_key), labels={"keyframes": labelled})
    earlier: dict[str, Any] = {}
    for other in repo.labelled_references(session, coach.id, reference.motion, proposed.size):
        has_labels = bool((other.labels or {}).get("keyframes"))
        if other.id != reference.id and has_labels and other.folder_key and len(earlier) < 3:
            earlier[str(other.id)] = load_reference(
                storage.path(other.folder_key), labels=other.labels
            )
    pending = [k for k in proposed.keyframes if str(k) not in labelled]
    try:
        proposals = propose_labels(model, earlier=earlier)
    except LabelError:  # nothing labelled yet, or only frames with every joint hidden
        proposals = {}
    order = labelling_order(proposals, model.labels) if proposals else pending
    return {
        "order": order,
        "keyframes": {
            str(frame): {
                "source": proposal.source,
                "origin": proposal.origin,
                "joints": {
                    name: None
                    if not np.all(np.isfinite(proposal.joints[i]))
                    else {
                        "x": round(float(proposal.joints[i][0]), 1),
                        "y": round(float(proposal.joints[i][1]), 1),
                        "confidence": round(float(proposal.confidence[i]), 3),
                        "carried": bool(proposal.carried[i]),
                    }
                    for i, name in enumerate(JOINT_NAMES)
                },
            }
            for frame, proposal in sorted(proposals.items())
        },
    }


def write_thumbnail(folder: Any, frame: int, image: Any) -> None:
    """The full-resolution picture of key frame ``frame``, for the labelling page."""
    cv2.imwrite(str(folder / f"keyframe_{frame:05d}.png"), image)


class _Digest:
    """Chunks passed through while their SHA-256 is taken, over what else the request asks."""

    def __init__(self, chunks: Iterable[bytes], *parts: object, of_bytes: bool = True) -> None:
        self.chunks = chunks
        self.of_bytes = of_bytes
        self.hash = hashlib.sha256("|".join(str(p) for p in parts).encode())

    def __iter__(self) -> Iterator[bytes]:
        for chunk in self.chunks:
            if self.of_bytes:
                self.hash.update(chunk)
            yield chunk

    def hexdigest(self) -> str:
        return self.hash.hexdigest()


def create_trial(
    session: Session,
    storage: Storage,
    settings: Settings,
    coach: Coach,
    *,
    athlete_id: uuid.UUID,
    reference_id: uuid.UUID,
    session_id: uuid.UUID | None,
    video: Iterable[bytes] | None,
    video_type: str | None,
    idempotency_key: str | None,
    upload_id: uuid.UUID | None = None,
) -> tuple[Trial, Job | None, bool]:
    """Store a trial and its job; returns (trial, job, created).

    An idempotency key is bound to its request (athlete, reference, session and the video's
    bytes, or the resumable upload named): the same key with the same request returns the
    first trial and its job, created False, however many arrive at once; with another request
    it is a 422. ``video`` is None for an upload that a first request with the key used up.
    """
    trial_id = uuid.uuid4()
    folder = f"coaches/{coach.id}/trials/{trial_id}"
    parts: tuple[object, ...] = (athlete_id, reference_id, session_id)
    if upload_id is not None:
        parts = (*parts, f"upload {upload_id}")
    digest = _Digest(video or (), *parts, of_bytes=upload_id is None)
    existing = (
        repo.trial_by_idempotency_key(session, coach.id, idempotency_key)
        if idempotency_key
        else None
    )
    if existing is not None and upload_id is not None:
        return _replay(session, existing, digest.hexdigest(), idempotency_key)
    if video is None:
        raise NotFound(f"no upload {upload_id}", field="upload_id")
    try:
        if existing is None:
            _check_trial_targets(session, coach, athlete_id, reference_id, session_id)
        store_video(storage, settings, f"{folder}/video.mp4", digest, video_type)
        if existing is not None:
            storage.delete(folder)
            return _replay(session, existing, digest.hexdigest(), idempotency_key)
        trial = repo.add(
            session,
            Trial(
                id=trial_id, coach_id=coach.id, athlete_id=athlete_id, session_id=session_id,
                reference_id=reference_id, idempotency_key=idempotency_key,
                request_digest=digest.hexdigest(), video_key=f"{folder}/video.mp4",
            ),
        )  # fmt: skip
        job = repo.add(
            session, Job(coach_id=coach.id, kind=JobKind.ANALYSE_TRIAL, target_id=trial.id)
        )
    except IntegrityError:
        # Another request with the same key stored its trial first (the database held this one
        # until that one committed): this one is its replay.
        session.rollback()
        storage.delete(folder)
        if not idempotency_key:
            raise
        winner = repo.trial_by_idempotency_key(session, coach.id, idempotency_key)
        if winner is None:
            raise
        return _replay(session, winner, digest.hexdigest(), idempotency_key)
    except BaseException:
        session.rollback()
        storage.delete(folder)
        raise
    return trial, job, True


def _check_trial_targets(
    session: Session, coach: Coach, athlete_id: uuid.UUID, reference_id: uuid.UUID,
    session_id: uuid.UUID | None,
) -> None:  # fmt: skip
    get_owned(session, Athlete, coach, athlete_id, "athlete")
    if session_id is not None:
        practice = get_owned(session, PracticeSession, coach, session_id, "session")
        if practice.athlete_id != athlete_id:
            raise Invalid("the session belongs to another athlete", field="session_id")
    reference = get_owned(session, Reference, coach, reference_id, "reference")
    if reference.status != ReferenceStatus.READY:
        raise Conflict(
            f"reference {reference_id} is {reference.status}, not ready", field="reference_id"
        )


def _replay(
    session: Session, trial: Trial, digest: str, key: str | None
) -> tuple[Trial, Job | None, bool]:
    if trial.request_digest is not None and trial.request_digest != digest:
        raise Invalid(
            f"Idempotency-Key {key!r} was used for another request (another video, athlete, "
            "reference or session); use a new key for a new upload",
            field="Idempotency-Key",
        )
    return trial, repo.first_job(session, trial.id), False


def reanalyse(session: Session, coach: Coach, trial_id: uuid.UUID, reference_id: uuid.UUID) -> Job:
    trial = get_owned(session, Trial, coach, trial_id, "trial")
    reference = get_owned(session, Reference, coach, reference_id, "reference")
    if reference.status != ReferenceStatus.READY:
        raise Conflict(
            f"reference {reference_id} is {reference.status}, not ready", field="reference_id"
        )
    if trial.status in PENDING or repo.active_job(session, trial.id):
        raise Conflict(f"trial {trial_id} is still being analysed (its videos are being drawn)")
    trial.reference_id = reference.id
    trial.status = TrialStatus.QUEUED
    session.flush()
    return repo.add(session, Job(coach_id=coach.id, kind=JobKind.ANALYSE_TRIAL, target_id=trial.id))


def retry_job(session: Session, coach: Coach, job_id: uuid.UUID) -> Job:
    """A new job doing what a failed one did, its trial or reference back in the state before
    it; the failed job stays as it was, for the record."""
    job = get_owned(session, Job, coach, job_id, "job")
    if job.state != JobState.FAILED:
        raise Conflict(f"job {job_id} is {job.state}; only a failed job can be retried")
    if job.kind == JobKind.ANALYSE_TRIAL:
        trial = get_owned(session, Trial, coach, job.target_id, "trial")
        if trial.status != TrialStatus.FAILED:
            raise Conflict(f"trial {trial.id} is {trial.status}: a later job has taken it over")
        trial.status, trial.error = TrialStatus.QUEUED, None
    else:
        reference = get_owned(session, Reference, coach, job.target_id, "reference")
        if reference.status != ReferenceStatus.FAILED:
            raise Conflict(
                f"reference {reference.id} is {reference.status}: a later job has taken it over"
            )
        reference.status = (
            ReferenceStatus.PROCESSING
            if job.kind == JobKind.PROPOSE_KEYFRAMES
            else ReferenceStatus.TRACKING
        )
        reference.error = None
    session.flush()
    return repo.add(session, Job(coach_id=coach.id, kind=job.kind, target_id=job.target_id))


# --- erasure and keys -------------------------------------------------------------------


def _folder(coach_id: uuid.UUID, kind: str, row_id: uuid.UUID) -> str:
    return owned_folder(coach_id, kind, row_id)


def delete_trial(session: Session, coach: Coach, trial_id: uuid.UUID) -> list[str]:
    """Remove a trial and its jobs; returns its storage folder, to delete once committed."""
    trial = get_owned(session, Trial, coach, trial_id, "trial")
    repo.delete_jobs_of(session, [trial.id])
    session.delete(trial)
    session.flush()
    return [_folder(coach.id, "trials", trial_id)]


def delete_session(session: Session, coach: Coach, session_id: uuid.UUID) -> list[str]:
    """Remove a practice session and its report; its trials stay, without a session."""
    practice = get_owned(session, PracticeSession, coach, session_id, "session")
    repo.detach_trials(session, practice.id)
    session.delete(practice)
    session.flush()
    return [_folder(coach.id, "sessions", session_id)]


def delete_athlete(session: Session, coach: Coach, athlete_id: uuid.UUID) -> list[str]:
    """Erase an athlete: their trials (videos, joints, plots, videos drawn), their sessions and
    reports, and the jobs that worked on them; returns the folders to delete once committed."""
    athlete = get_owned(session, Athlete, coach, athlete_id, "athlete")
    trials, sessions = repo.athlete_rows(session, athlete.id)
    repo.delete_jobs_of(session, trials)
    session.expunge(athlete)
    repo.delete_athlete_rows(session, athlete_id)
    session.flush()
    return [_folder(coach.id, "trials", t) for t in trials] + [
        _folder(coach.id, "sessions", s) for s in sessions
    ]


def delete_reference(session: Session, coach: Coach, reference_id: uuid.UUID) -> list[str]:
    """Remove a reference no trial is measured against, its jobs and (returned) its files."""
    reference = get_owned(session, Reference, coach, reference_id, "reference")
    used = repo.trials_using(session, reference.id)
    if used:
        raise Conflict(
            f"reference {reference_id} is the reference of {used} trial(s); delete them or "
            "reanalyse them against another reference first",
            field="reference_id",
        )
    repo.delete_jobs_of(session, [reference.id])
    session.delete(reference)
    session.flush()
    return [_folder(coach.id, "references", reference_id)]


def list_keys(session: Session, coach: Coach) -> list[ApiKey]:
    return list(repo.api_key_rows(session, coach.id))


def revoke_key(session: Session, coach: Coach, prefix: str) -> ApiKey:
    """Revoke the coach's key that starts with ``prefix`` (as listed); it stops working at once."""
    found = [k for k in repo.api_key_rows(session, coach.id) if k.prefix == prefix]
    if not found:
        raise NotFound(f"no key {prefix!r}", field="prefix")
    key = found[0]
    if key.revoked_at is None:
        key.revoked_at = now()
        session.flush()
    return key


# --- comparisons ---------------------------------------------------------------------------


def compare(
    session: Session, storage: Storage, coach: Coach, trial_ids: list[uuid.UUID],
    reference_ids: list[uuid.UUID], pose: str,
) -> dict[str, Any]:  # fmt: skip
    """Dissimilarity matrices (eq. 6.1 and the order-type distance), MDS, rank inconsistency."""
    from coach_core.backswing import pose_at

    items: list[tuple[str, dict[str, Any]]] = []
    for trial_id in trial_ids:
        trial = get_owned(session, Trial, coach, trial_id, "trial")
        if trial.status != TrialStatus.DONE or not trial.joints_key:
            raise Conflict(f"trial {trial_id} has no results yet", field="trial_ids")
        items.append((f"trial:{trial_id}", load_joints(storage, trial.joints_key)))
    for reference_id in reference_ids:
        reference = get_owned(session, Reference, coach, reference_id, "reference")
        if reference.status != ReferenceStatus.READY or not reference.joints_key:
            raise Conflict(f"reference {reference_id} is not ready", field="reference_ids")
        items.append((f"reference:{reference_id}", load_joints(storage, reference.joints_key)))
    if len(items) < 3:
        raise Invalid(
            "a comparison needs at least 3 trials and references in all", field="trial_ids"
        )
    if pose == "top":
        from coach_core.events import detect_golf_events

        shapes = []
        for name, joints in items:
            try:
                top = detect_golf_events(joints["joints"], joints["fps"]).frames["top"]
            except CoachError as error:
                raise Invalid(f"{name}: {error.message}", field="pose") from None
            shapes.append(pose_at(joints["joints"], top))
        metric = dissimilarity_matrix(shapes, pose_dissimilarity)
        qualitative = dissimilarity_matrix(shapes, order_type_distance)
    else:
        from coach_core.similarity import motion_dissimilarity, qualitative_motion_distance

        motions = [j["joints"] for _, j in items]
        metric = dissimilarity_matrix(motions, lambda a, b: motion_dissimilarity(a, b)[0])
        qualitative = dissimilarity_matrix(motions, qualitative_motion_distance)
    coordinates = classical_mds(np.sqrt(metric))
    return {
        "items": [name for name, _ in items],
        "pose": pose,
        "dissimilarity": np.round(metric, 6).tolist(),
        "order_type_distance": np.round(qualitative, 3).tolist(),
        "mds": np.round(coordinates, 5).tolist(),
        "rank_inconsistency": round(rank_inconsistency(metric, qualitative), 4),
    }


def load_joints(storage: Storage, key: str) -> dict[str, Any]:
    """A stored joints document's joints (n_frames, 15, 2) and fps."""
    document = json.loads(storage.path(key).read_text())
    return {"joints": np.asarray(document["joints"], dtype=float), "fps": float(document["fps"])}


__all__ = ["load_reference", "save_reference"]


# --- similarity queries over stored references ------------------------------------------------


@dataclass
class FeatureBank:
    version: tuple[int, Any]
    ids: list[str]
    names: list[str]
    top: np.ndarray
    motion: np.ndarray


class FeatureIndex:
    """Per coach and motion, the stored reference features as two complex matrices, reloaded
    only when the set of ready references changes."""

    def __init__(self) -> None:
        self.banks: dict[tuple[uuid.UUID, str], FeatureBank] = {}

    def bank(self, session: Session, coach_id: uuid.UUID, motion: str) -> FeatureBank:
        version = repo.reference_features_version(session, coach_id, motion)
        cached = self.banks.get((coach_id, motion))
        if cached is not None and cached.version == version:
            return cached
        rows = repo.reference_features(session, coach_id, motion)

        def matrix(column: int) -> np.ndarray:
            if not rows:
                return np.zeros((0, 0), np.complex128)
            return np.stack([np.frombuffer(r[column], dtype=np.complex64) for r in rows]).astype(
                np.complex128
            )

        bank = FeatureBank(
            version, [str(r[0]) for r in rows], [r[1] for r in rows], matrix(2), matrix(3)
        )
        self.banks[(coach_id, motion)] = bank
        return bank


def similar_references(
    session: Session, storage: Storage, index: FeatureIndex, coach: Coach,
    trial_id: uuid.UUID, pose: str, limit: int,
) -> dict[str, Any]:  # fmt: skip
    """The coach's stored references of the trial's motion nearest to the trial (eq. 6.1)."""
    from coach_core.assess import similarity_features
    from coach_core.events import SwingEvents

    trial = get_owned(session, Trial, coach, trial_id, "trial")
    if trial.status != TrialStatus.DONE or not trial.joints_key or not trial.results:
        raise Conflict(f"trial {trial_id} has no results yet", field="trial_id")
    assessment = trial.results.get("assessment") or {}
    frames = (assessment.get("events") or {}).get("frames")
    if not frames:
        raise Conflict(f"trial {trial_id} has no swing events to compare", field="trial_id")
    reference = get_owned(session, Reference, coach, trial.reference_id, "reference")
    data = load_joints(storage, trial.joints_key)
    events = SwingEvents({k: float(v) for k, v in frames.items()}, data["fps"])
    top, motion = similarity_features(data["joints"], events)
    bank = index.bank(session, coach.id, reference.motion)
    if not bank.ids:
        return {
            "measure": "procrustes",
            "pose": pose,
            "references": [],
            "rank": None,
            "searched": 0,
        }
    matrix = bank.top if pose == "top" else bank.motion
    query = top if pose == "top" else motion
    distances = vector_dissimilarities(query, matrix)
    order = np.argsort(distances, kind="stable")[:limit]
    nearest = int(order[0])
    among = vector_dissimilarities(matrix[nearest], matrix)
    among[nearest] = np.inf
    rank = 1 + int((among < distances[nearest]).sum())
    return {
        "measure": "procrustes",
        "pose": pose,
        "rank": rank,
        "searched": len(bank.ids),
        "references": [
            {
                "reference_id": bank.ids[i],
                "name": bank.names[i],
                "distance": round(float(distances[i]), 6),
                "likeness": round(likeness(float(distances[i])), 1),
            }
            for i in order
        ],
    }
