"""Virtual Coach core: key-framed silhouette joint tracking and its building blocks.

Conventions, once for the whole package:

- Images are NumPy arrays of shape ``(height, width, 3)``, ``uint8``, in OpenCV's BGR order.
- Points and joints are pixel ``(x, y)``: x grows to the right, y grows **downward**; arrays of
  joints have shape ``(n_frames, 15, 2)`` in the order of :data:`JOINT_NAMES`.
- Times are frame indices unless a name says seconds (``_s``); ``fps`` is frames per second.
- A missing or undecidable joint is NaN (positions) with confidence 0.

Nothing here reads settings, touches a database or knows about HTTP; every numeric parameter is
a documented keyword argument with a default.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .background import estimate_background, estimate_shift
    from .errors import (
        CoachError,
        CorruptVideoError,
        EmptyVideoError,
        InvalidInputError,
        LabelError,
        NotAVideoError,
        VideoError,
        VideoTooLargeError,
        VideoTooLongError,
    )
    from .joint_transfer import apply_homography, fit_affine, fit_homography, transfer_joints
    from .keyframes import (
        KeyFrameOptions,
        KeyFrameSet,
        associate,
        association_strength,
        cover_keyframes,
        propose_keyframes,
    )
    from .labelling import Proposal, labelling_order, propose_labels
    from .postprocess import fill_gaps, refine_trajectories
    from .reference import (
        Reference,
        add_keyframe,
        build_reference,
        build_reference_video,
        keyframe_of,
        labels_document,
        load_reference,
        parse_labels,
        remove_keyframe,
        save_reference,
        track_frames,
        track_video,
    )
    from .shape_matching import (
        Match,
        MatchWeights,
        SilhouetteDescriptor,
        eq72_distance,
        greedy_match,
        match_silhouettes,
        point_costs,
        shape_context,
    )
    from .silhouettes import BackgroundModel, Silhouette, extract_silhouette
    from .skeleton import JOINT_INDEX, JOINT_NAMES, LIMBS, N_JOINTS, SYMMETRIC_JOINTS
    from .tracking import KeyFrame, KeyFrameTracker, TrackerOptions, TrackResult
    from .video import (
        VideoInfo,
        iter_frames,
        probe_and_sample,
        probe_and_spool,
        probe_video,
        read_video,
        sample_indices,
    )

# Each public name, by the module that defines it: a module is imported when one of its names is
# first used, so that a command which needs none of the analysis (``coach --help``) starts at
# once, and ``from coach_core import x`` still works as ever.
_MODULES: dict[str, str] = {
    "estimate_background": "background",
    "estimate_shift": "background",
    "CoachError": "errors",
    "CorruptVideoError": "errors",
    "EmptyVideoError": "errors",
    "InvalidInputError": "errors",
    "LabelError": "errors",
    "NotAVideoError": "errors",
    "VideoError": "errors",
    "VideoTooLargeError": "errors",
    "VideoTooLongError": "errors",
    "apply_homography": "joint_transfer",
    "fit_affine": "joint_transfer",
    "fit_homography": "joint_transfer",
    "transfer_joints": "joint_transfer",
    "KeyFrameOptions": "keyframes",
    "KeyFrameSet": "keyframes",
    "associate": "keyframes",
    "association_strength": "keyframes",
    "cover_keyframes": "keyframes",
    "propose_keyframes": "keyframes",
    "Proposal": "labelling",
    "labelling_order": "labelling",
    "propose_labels": "labelling",
    "fill_gaps": "postprocess",
    "refine_trajectories": "postprocess",
    "Reference": "reference",
    "add_keyframe": "reference",
    "build_reference": "reference",
    "build_reference_video": "reference",
    "keyframe_of": "reference",
    "labels_document": "reference",
    "load_reference": "reference",
    "parse_labels": "reference",
    "remove_keyframe": "reference",
    "save_reference": "reference",
    "track_frames": "reference",
    "track_video": "reference",
    "Match": "shape_matching",
    "MatchWeights": "shape_matching",
    "SilhouetteDescriptor": "shape_matching",
    "eq72_distance": "shape_matching",
    "greedy_match": "shape_matching",
    "match_silhouettes": "shape_matching",
    "point_costs": "shape_matching",
    "shape_context": "shape_matching",
    "BackgroundModel": "silhouettes",
    "Silhouette": "silhouettes",
    "extract_silhouette": "silhouettes",
    "JOINT_INDEX": "skeleton",
    "JOINT_NAMES": "skeleton",
    "LIMBS": "skeleton",
    "N_JOINTS": "skeleton",
    "SYMMETRIC_JOINTS": "skeleton",
    "KeyFrame": "tracking",
    "KeyFrameTracker": "tracking",
    "TrackerOptions": "tracking",
    "TrackResult": "tracking",
    "VideoInfo": "video",
    "iter_frames": "video",
    "probe_and_sample": "video",
    "probe_and_spool": "video",
    "probe_video": "video",
    "read_video": "video",
    "sample_indices": "video",
}


def __getattr__(name: str) -> Any:
    module = _MODULES.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_MODULES])


__all__ = [
    "JOINT_INDEX",
    "JOINT_NAMES",
    "LIMBS",
    "N_JOINTS",
    "SYMMETRIC_JOINTS",
    "BackgroundModel",
    "CoachError",
    "CorruptVideoError",
    "EmptyVideoError",
    "InvalidInputError",
    "KeyFrame",
    "KeyFrameOptions",
    "KeyFrameSet",
    "KeyFrameTracker",
    "LabelError",
    "Match",
    "MatchWeights",
    "NotAVideoError",
    "Proposal",
    "Reference",
    "Silhouette",
    "SilhouetteDescriptor",
    "TrackResult",
    "TrackerOptions",
    "VideoError",
    "VideoInfo",
    "VideoTooLargeError",
    "VideoTooLongError",
    "add_keyframe",
    "apply_homography",
    "associate",
    "association_strength",
    "build_reference",
    "build_reference_video",
    "cover_keyframes",
    "eq72_distance",
    "estimate_background",
    "estimate_shift",
    "extract_silhouette",
    "fill_gaps",
    "fit_affine",
    "fit_homography",
    "greedy_match",
    "iter_frames",
    "keyframe_of",
    "labelling_order",
    "labels_document",
    "load_reference",
    "match_silhouettes",
    "parse_labels",
    "point_costs",
    "probe_and_sample",
    "probe_and_spool",
    "probe_video",
    "propose_keyframes",
    "propose_labels",
    "read_video",
    "refine_trajectories",
    "remove_keyframe",
    "sample_indices",
    "save_reference",
    "shape_context",
    "track_frames",
    "track_video",
    "transfer_joints",
]
