"""Typed errors of the core. Every message names what was wrong and what is allowed."""

from __future__ import annotations


class CoachError(Exception):
    """Base class of every error the core raises on bad input."""

    #: A short machine-readable code, stable across releases.
    code = "coach_error"

    def __init__(self, message: str, *, field: str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.field = field

    def __reduce__(self) -> tuple[object, ...]:
        # Pickled whole (an error raised in another process): the field too, not the message
        # alone.
        return (_restore, (type(self), self.message, self.field))


def _restore(kind: type[CoachError], message: str, field: str | None) -> CoachError:
    return kind(message, field=field)


class InvalidInputError(CoachError, ValueError):
    """An argument has the wrong shape, type or value."""

    code = "invalid_input"


class VideoError(CoachError):
    """A video cannot be used."""

    code = "video_error"


class NotAVideoError(VideoError):
    code = "not_a_video"


class CorruptVideoError(VideoError):
    code = "corrupt_video"


class EmptyVideoError(VideoError):
    code = "empty_video"


class VideoTooLongError(VideoError):
    code = "video_too_long"


class VideoTooLargeError(VideoError):
    code = "video_too_large"


class LabelError(CoachError, ValueError):
    """Joint labels for key frames are malformed."""

    code = "invalid_labels"


class NoSwingError(InvalidInputError):
    """The motion holds no full swing to measure."""

    code = "no_swing"
