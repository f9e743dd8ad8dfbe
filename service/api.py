"""HTTP layer: the problem documents every error is answered with, and the routes of
:mod:`service.routes` gathered under ``/v1``. No business logic here."""

from __future__ import annotations

import errno
import logging
from typing import Any

from fastapi import APIRouter, FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import OperationalError
from sqlalchemy.exc import TimeoutError as PoolTimeout
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

from .errors import ServiceError
from .routes import athletes, coaches, comparisons, jobs, references, sessions, trials, uploads
from .routes import pages as pages_routes
from .schemas import Problem
from .storage import StorageUnavailable

log = logging.getLogger("virtual_coach.api")

PROBLEMS: dict[int | str, dict[str, Any]] = {
    code: {"model": Problem, "content": {"application/problem+json": {}}}
    for code in (400, 401, 403, 404, 409, 413, 415, 422, 503)
}


def problem_response(
    status: int, type_: str, title: str, detail: str, field: str | None
) -> JSONResponse:
    body = {"type": type_, "title": title, "status": status, "detail": detail, "field": field}
    return JSONResponse(body, status_code=status, media_type="application/problem+json")


def _unavailable(detail: str) -> JSONResponse:
    response = problem_response(503, "/problems/unavailable", "Service unavailable", detail, None)
    response.headers["Retry-After"] = "5"
    return response


#: The methods a 405's ``Allow`` names, where routes serve them.
METHODS = ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE")


def _allowed_methods(request: Request) -> list[str]:
    """Every method some route serves at the request's path. A path's methods are often routes
    of their own, and the router's 405 names only the first that matched the path; so each
    method is asked of the routes (their public ``matches``) in turn."""
    routes = request.app.router.routes
    return [
        method
        for method in METHODS
        if any(
            route.matches({**request.scope, "method": method})[0] is Match.FULL for route in routes
        )
    ]


def _sent_json(request: Request) -> bool:
    """Whether the request's body is read as JSON: by FastAPI's rule, a media type of
    ``application/json`` or ``application/<anything>+json``, in any case."""
    media = request.headers.get("content-type", "").split(";", 1)[0].strip().lower()
    kind, _, subtype = media.partition("/")
    return kind == "application" and (subtype == "json" or subtype.endswith("+json"))


def _body_hint(request: Request, message: str) -> str:
    """The validation message for a body that is not the JSON object expected, with what to send
    where the body was not read as JSON."""
    if _sent_json(request):
        return message
    return f"{message}: send the body as a JSON object, with Content-Type: application/json"


def install_handlers(app: FastAPI) -> None:
    """Every error the service answers is a problem document (RFC 9457)."""

    @app.exception_handler(ServiceError)
    async def _service_error(_: Request, error: ServiceError) -> JSONResponse:
        return problem_response(error.status, error.type, error.title, error.detail, error.field)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, error: RequestValidationError) -> JSONResponse:
        first = error.errors()[0] if error.errors() else {"loc": [], "msg": "invalid request"}
        location = list(first.get("loc", []))
        message = str(first.get("msg"))
        if first.get("type") == "json_invalid":
            parts = ["body"]  # the location's number is a character offset, not a field
        elif location == ["body"]:  # the body as a whole: not the object expected
            parts, message = ["body"], _body_hint(request, message)
        else:
            parts = [p for p in location if p not in ("body", "query", "path", "header")]
        field = ".".join(str(p) for p in parts) or None
        return problem_response(422, "/problems/invalid", "Invalid input", message, field)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, error: StarletteHTTPException) -> JSONResponse:
        cause = error.__cause__
        if isinstance(cause, ServiceError):  # raised while the body was read (its limit)
            return problem_response(
                cause.status, cause.type, cause.title, cause.detail, cause.field
            )
        titles = {404: "No such resource", 405: "Method not allowed", 400: "Bad request"}
        detail = str(error.detail)
        if error.status_code == 404 and detail == "Not Found":
            detail = f"no route {request.url.path}"
        headers = dict(error.headers or {})
        if error.status_code == 405:
            allowed = _allowed_methods(request) or [headers.get("Allow", "")]
            detail = (
                f"{request.method} is not allowed on {request.url.path}; "
                f"allowed: {', '.join(allowed)}"
            )
            headers["Allow"] = ", ".join(allowed)
        response = problem_response(
            error.status_code, "about:blank", titles.get(error.status_code, "HTTP error"),
            detail, None,
        )  # fmt: skip
        response.headers.update(headers)
        return response

    @app.exception_handler(OperationalError)
    async def _database_down(_: Request, error: OperationalError) -> JSONResponse:
        log.error("database unavailable: %s", error.orig)
        return _unavailable("the database does not answer; nothing was changed, try again shortly")

    @app.exception_handler(PoolTimeout)
    async def _busy(_: Request, error: PoolTimeout) -> JSONResponse:
        log.error("no database connection free: %s", error)
        return _unavailable("the service is too busy to answer; nothing was changed, try again")

    @app.exception_handler(StorageUnavailable)
    async def _storage_down(_: Request, error: StorageUnavailable) -> JSONResponse:
        log.error("object store unavailable: %s", error)
        return _unavailable(
            "the object store does not answer; nothing was stored, try again shortly"
        )

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, error: Exception) -> JSONResponse:
        if isinstance(error, OSError) and error.errno == errno.ENOSPC:
            return problem_response(
                507, "/problems/storage-full", "Insufficient storage",
                "the service's storage is full; nothing was stored", None,
            )  # fmt: skip
        log.error("%s %s failed", request.method, request.url.path, exc_info=error)
        return problem_response(
            500, "/problems/internal", "Internal error",
            "the service failed on this request; it has been logged", None,
        )  # fmt: skip


router = APIRouter(prefix="/v1", responses=PROBLEMS)
for _module in (coaches, athletes, sessions, references, uploads, trials, jobs, comparisons):
    router.include_router(_module.router)
pages = pages_routes.router
