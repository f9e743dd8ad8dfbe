"""References: uploaded, key frames proposed, added and removed, labelled (with
proposals), erased."""

from __future__ import annotations

import uuid
from typing import Annotated, Any

from fastapi import APIRouter, File, Form, Request, Response, UploadFile
from fastapi.responses import FileResponse

from .. import repository as repo
from .. import services
from ..errors import NotFound
from ..models import Reference
from ..schemas import (
    KeyFrameIn,
    LabelProposalsOut,
    LabelsIn,
    LabelsPatch,
    Name,
    ReferenceAccepted,
    ReferenceOut,
)
from ..states import WORKING, ReferenceStatus
from .deps import (
    REFERENCE_FILE,
    UPLOAD_ID,
    CoachDep,
    PageDep,
    SessionDep,
    WaitDep,
    commit_and_enqueue,
    erase,
    file_chunks,
    job_out,
    reference_out,
    stored_file,
    used_up,
    video_source,
    wait_for,
)

router = APIRouter()


@router.post("/references", status_code=202, response_model=ReferenceAccepted, tags=["references"])
def create_reference(
    request: Request, session: SessionDep, coach: CoachDep,
    name: Annotated[Name, Form()],
    video: Annotated[UploadFile | None, File(description=REFERENCE_FILE)] = None,
    upload_id: Annotated[uuid.UUID | None, Form(description=UPLOAD_ID)] = None,
    motion: Annotated[str, Form(max_length=40)] = "golf",
    background: Annotated[UploadFile | None, File(description="empty-scene plate")] = None,
    keyframes: Annotated[int | None, Form(ge=1, le=40, description=(
        "Propose exactly this many key frames, chosen to cover the poses: fewer to label, "
        "less accurate between them. Default: the thesis's threshold rule (up to 40)."))] = None,
) -> Any:  # fmt: skip
    """Upload a reference trial (and, optionally, a plate of the empty scene). 202 with a job
    that proposes its key frames; the reference is then ``labelling``."""
    state = request.app.state
    chunks, video_type = video_source(request, coach, video, upload_id)
    reference, job = services.create_reference(
        session, state.storage, state.settings, coach, name=name, motion=motion,
        video=chunks, video_type=video_type,
        background=file_chunks(background) if background is not None else None,
        background_type=background.content_type if background is not None else None,
        keyframe_budget=keyframes,
    )  # fmt: skip
    commit_and_enqueue(request, session, job)
    used_up(request, coach, upload_id)
    return {"reference": reference_out(request, reference), "job": job_out(request, job)}


@router.get("/references", response_model=list[ReferenceOut], tags=["references"])
def list_references(
    request: Request, response: Response, session: SessionDep, coach: CoachDep, page: PageDep,
    status: ReferenceStatus | None = None,
    motion: str | None = None,
) -> Any:  # fmt: skip
    """The coach's references, oldest first; filtered by status and motion."""
    rows, total = repo.list_owned(
        session, Reference, coach.id, limit=page.limit, offset=page.offset, status=status,
        motion=motion,
    )  # fmt: skip
    return page.answer(request, response, [reference_out(request, r) for r in rows], total)


@router.get("/references/{reference_id}", response_model=ReferenceOut, tags=["references"])
def get_reference(
    reference_id: uuid.UUID, request: Request, session: SessionDep, coach: CoachDep,
    wait: WaitDep = 0.0,
) -> Any:  # fmt: skip
    """One reference: status, key frames (labelled or not, with thumbnails), labels, events.
    With ``wait``, answered once its key frames are proposed (``labelling``), it is tracked
    (``ready``) or it has ``failed``, or at the end of the wait."""
    reference = wait_for(
        session, lambda: services.get_owned(session, Reference, coach, reference_id, "reference"),
        lambda row: row.status not in WORKING, wait,
    )  # fmt: skip
    return reference_out(request, reference)


@router.delete("/references/{reference_id}", status_code=204, tags=["references"])
def delete_reference(
    reference_id: uuid.UUID, request: Request, session: SessionDep, coach: CoachDep
) -> Response:
    """Remove a reference that no trial is measured against (409 otherwise), with its files."""
    return erase(request, session, services.delete_reference(session, coach, reference_id))


@router.get(
    "/references/{reference_id}/keyframes/{frame}/thumbnail",
    response_class=FileResponse, tags=["references"], name="keyframe_thumbnail",
)  # fmt: skip
def keyframe_thumbnail(
    reference_id: uuid.UUID, frame: int, request: Request, session: SessionDep, coach: CoachDep
) -> Any:
    """The picture of one key frame, as the labelling page shows it (PNG)."""
    reference = services.get_owned(session, Reference, coach, reference_id, "reference")
    if frame not in (reference.keyframes or []):
        raise NotFound(
            f"frame {frame} is not a key frame of reference {reference_id}", field="frame"
        )
    return stored_file(
        request, f"{reference.folder_key}/keyframe_{frame:05d}.png", "image/png",
        f"the picture of key frame {frame}",
    )  # fmt: skip


@router.put(
    "/references/{reference_id}/labels",
    status_code=202,
    response_model=ReferenceAccepted,
    tags=["references"],
)
def put_labels(
    reference_id: uuid.UUID, body: LabelsIn, request: Request, session: SessionDep,
    coach: CoachDep,
) -> Any:  # fmt: skip
    """Save the joints of the key frames labelled so far (full-resolution pixels, y down; null
    for a hidden joint). The body holds every labelled key frame: it replaces the labels, and a
    key frame left out is unlabelled again. Once every key frame is labelled, 202 with the job
    that tracks the reference; before, the labels are kept and the reference stays
    ``labelling``."""
    return _save_labels(request, session, coach, reference_id, body, merge=False)


@router.patch(
    "/references/{reference_id}/labels",
    status_code=202,
    response_model=ReferenceAccepted,
    tags=["references"],
)
def patch_labels(
    reference_id: uuid.UUID, body: LabelsPatch, request: Request, session: SessionDep,
    coach: CoachDep,
) -> Any:  # fmt: skip
    """Save the joints of the key frames in the body (each replaced whole; null unlabels a
    frame), keeping the other labelled key frames: a coach's confirmed or corrected frame, one
    at a time, so that two pages saving different frames keep both. Events given replace those
    of the same name; null removes one. As ``PUT``: once every key frame is labelled, 202 with
    the job that tracks the reference; before, the reference stays ``labelling``."""
    return _save_labels(request, session, coach, reference_id, body, merge=True)


def _save_labels(
    request: Request, session: SessionDep, coach: CoachDep, reference_id: uuid.UUID,
    body: LabelsIn | LabelsPatch, *, merge: bool,
) -> dict[str, Any]:  # fmt: skip
    """The labels saved (replaced, or merged into those stored), the tracking job queued once
    every key frame is labelled, and the answer both operations give."""
    reference, job = services.set_labels(
        session, coach, reference_id, body.model_dump(), merge=merge
    )
    commit_and_enqueue(request, session, job)
    return {"reference": reference_out(request, reference), "job": job_out(request, job)}


@router.get(
    "/references/{reference_id}/proposals",
    response_model=LabelProposalsOut,
    tags=["references"],
)
def label_proposals(
    reference_id: uuid.UUID, request: Request, session: SessionDep, coach: CoachDep
) -> Any:
    """Joints proposed for the key frames not labelled yet, tracked from the labelled ones (and
    from the coach's earlier references of the same motion and frame size), each point with its
    confidence; ``order`` is the order to show them in. Save a confirmed frame with
    ``PATCH .../labels`` (that frame alone; a ``PUT`` holds every labelled frame) and ask
    again: every confirmed frame improves the rest."""
    return services.label_proposals(session, request.app.state.storage, coach, reference_id)


@router.post(
    "/references/{reference_id}/keyframes",
    status_code=201,
    response_model=ReferenceOut,
    tags=["references"],
)
def add_keyframe(
    reference_id: uuid.UUID, body: KeyFrameIn, request: Request, session: SessionDep,
    coach: CoachDep,
) -> Any:  # fmt: skip
    """Make any frame of the reference's video a key frame, to be labelled."""
    state = request.app.state
    reference = services.add_keyframe(session, state.storage, coach, reference_id, body.frame)
    session.commit()
    return reference_out(request, reference)


@router.delete(
    "/references/{reference_id}/keyframes/{frame}",
    response_model=ReferenceAccepted,
    tags=["references"],
)
def remove_keyframe(
    reference_id: uuid.UUID, frame: int, request: Request, session: SessionDep, coach: CoachDep
) -> Any:
    """Drop a key frame and its labels; the reference is tracked again once every key frame
    left is labelled."""
    reference, job = services.remove_keyframe(
        session, request.app.state.storage, coach, reference_id, frame
    )
    commit_and_enqueue(request, session, job)
    return {"reference": reference_out(request, reference), "job": job_out(request, job)}
