"""Resumable uploads (:mod:`service.uploads`): created, appended to, asked about, abandoned."""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from typing import Annotated, Any

import anyio.from_thread
from fastapi import APIRouter, Header, Request, Response
from starlette.concurrency import run_in_threadpool

from .. import uploads
from ..errors import UnsupportedMedia
from ..schemas import UploadIn, UploadOut
from .deps import CoachDep

router = APIRouter()


def offset_headers(upload: uploads.Upload) -> dict[str, str]:
    """Where the upload stands, as a tus client reads it."""
    return {"Upload-Offset": str(upload.offset), "Upload-Length": str(upload.length)}


def upload_out(request: Request, upload: uploads.Upload, response: Response) -> UploadOut:
    response.headers.update(offset_headers(upload))
    return UploadOut(
        id=upload.id, length=upload.length, offset=upload.offset, complete=upload.complete,
        content_type=upload.content_type, created_at=upload.created_at,
        expires_at=upload.expires_at, url=str(request.url_for("get_upload", upload_id=upload.id)),
    )  # fmt: skip


@router.post("/uploads", status_code=201, response_model=UploadOut, tags=["uploads"])
def create_upload(body: UploadIn, request: Request, response: Response, coach: CoachDep) -> Any:
    """Start a resumable upload of a video of ``length`` bytes, for a phone on a poor network.

    Send it in pieces with ``PATCH`` (any size up to the rest), each at the offset the upload
    holds; after a lost connection ``GET`` (or ``HEAD``) tells that offset, and the bytes that
    arrived before the loss are kept. A complete upload is named as ``upload_id`` in
    ``POST /v1/trials`` or ``POST /v1/references`` in place of the file, and is used up there;
    unused, it is removed after a day (``COACH_UPLOAD_EXPIRY_S``). A coach holds at most 20
    open at once (``COACH_MAX_OPEN_UPLOADS``): one more is a 409 until one is used, deleted or
    expired."""
    state = request.app.state
    upload = uploads.create_upload(
        state.storage, state.settings, coach, body.length, body.content_type
    )
    out = upload_out(request, upload, response)
    response.headers["Location"] = out.url
    return out


@router.get("/uploads/{upload_id}", response_model=UploadOut, tags=["uploads"])
def get_upload(upload_id: uuid.UUID, request: Request, response: Response, coach: CoachDep) -> Any:
    """How far a resumable upload has come: its ``offset`` (also the ``Upload-Offset``
    header) is where the next piece starts."""
    state = request.app.state
    upload = uploads.get_upload(state.storage, state.settings, coach, upload_id)
    return upload_out(request, upload, response)


@router.head(
    "/uploads/{upload_id}", status_code=200, tags=["uploads"], response_class=Response,
    responses={200: {"description": "No body: the offset is in the headers.", "content": None}},
)  # fmt: skip
def head_upload(upload_id: uuid.UUID, request: Request, coach: CoachDep) -> Response:
    """The offset of a resumable upload alone, in ``Upload-Offset`` (and ``Upload-Length``),
    as a tus client asks for it."""
    state = request.app.state
    upload = uploads.get_upload(state.storage, state.settings, coach, upload_id)
    return Response(status_code=200, headers=offset_headers(upload))


@router.patch(
    "/uploads/{upload_id}", response_model=UploadOut, tags=["uploads"],
    openapi_extra={"requestBody": {"required": True, "content": {
        "application/offset+octet-stream": {"schema": {"type": "string", "format": "binary"}}
    }}},
)  # fmt: skip
async def append_upload(
    upload_id: uuid.UUID, request: Request, response: Response, coach: CoachDep,
    upload_offset: Annotated[int, Header(alias="Upload-Offset", ge=0, description=(
        "Where this piece starts: the offset the upload holds (409 otherwise)."))],
) -> Any:  # fmt: skip
    """Append a piece of a resumable upload: the body's bytes (``Content-Type:
    application/offset+octet-stream``) at ``Upload-Offset``. Answers with the new offset; a
    piece that would pass the declared length is refused whole (422)."""
    kind = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if kind != "application/offset+octet-stream":
        raise UnsupportedMedia(
            f"a piece has content type {kind or 'none'!r}; send it as "
            "application/offset+octet-stream",
            field="content-type",
        )
    state = request.app.state
    stream = request.stream().__aiter__()

    async def following() -> bytes | None:
        try:
            return await stream.__anext__()
        except StopAsyncIteration:
            return None

    def pieces() -> Iterator[bytes]:
        # The body as it arrives, read from the worker thread that writes it.
        while (piece := anyio.from_thread.run(following)) is not None:
            yield piece

    upload = await run_in_threadpool(
        uploads.append, state.storage, state.settings, coach, upload_id, upload_offset, pieces()
    )
    return upload_out(request, upload, response)


@router.delete("/uploads/{upload_id}", status_code=204, tags=["uploads"])
def delete_upload(upload_id: uuid.UUID, request: Request, coach: CoachDep) -> Response:
    """Abandon a resumable upload: its bytes are removed."""
    state = request.app.state
    uploads.delete_upload(state.storage, state.settings, coach, upload_id)
    return Response(status_code=204)
