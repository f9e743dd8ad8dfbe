"""The service's error hierarchy; the API renders each as an RFC 9457 problem document."""

from __future__ import annotations


class ServiceError(Exception):
    status = 400
    type = "about:blank"
    title = "Bad request"

    def __init__(self, detail: str, *, field: str | None = None) -> None:
        super().__init__(detail)
        self.detail = detail
        self.field = field


class Unauthorised(ServiceError):
    status, type, title = 401, "/problems/unauthorised", "Missing or unknown API key"


class Forbidden(ServiceError):
    status, type, title = 403, "/problems/forbidden", "Not allowed"


class NotFound(ServiceError):
    status, type, title = 404, "/problems/not-found", "No such resource"


class Conflict(ServiceError):
    status, type, title = 409, "/problems/conflict", "Not in a state that allows this"


class TooLarge(ServiceError):
    status, type, title = 413, "/problems/too-large", "Upload too large"


class UnsupportedMedia(ServiceError):
    status, type, title = 415, "/problems/unsupported-media-type", "Unsupported content type"


class Invalid(ServiceError):
    status, type, title = 422, "/problems/invalid", "Invalid input"


class BadVideo(ServiceError):
    status, type, title = 422, "/problems/bad-video", "The video cannot be used"
