"""The 15-joint skeleton: joint names in their fixed order, limbs and left/right pairs."""

from __future__ import annotations

JOINT_NAMES: tuple[str, ...] = (
    "head",
    "neck",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "pelvis",
    "right_hip",
    "right_knee",
    "right_ankle",
    "left_hip",
    "left_knee",
    "left_ankle",
)
N_JOINTS = len(JOINT_NAMES)
JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINT_NAMES)}

#: Limbs as (parent, child) joint indices; the parent is the joint nearer the pelvis.
LIMBS: tuple[tuple[int, int], ...] = tuple(
    (JOINT_INDEX[a], JOINT_INDEX[b])
    for a, b in (
        ("neck", "head"),
        ("pelvis", "neck"),
        ("neck", "right_shoulder"),
        ("right_shoulder", "right_elbow"),
        ("right_elbow", "right_wrist"),
        ("neck", "left_shoulder"),
        ("left_shoulder", "left_elbow"),
        ("left_elbow", "left_wrist"),
        ("pelvis", "right_hip"),
        ("right_hip", "right_knee"),
        ("right_knee", "right_ankle"),
        ("pelvis", "left_hip"),
        ("left_hip", "left_knee"),
        ("left_knee", "left_ankle"),
    )
)

#: Left/right joint pairs as (right, left) indices.
SYMMETRIC_JOINTS: tuple[tuple[int, int], ...] = tuple(
    (JOINT_INDEX[f"right_{part}"], JOINT_INDEX[f"left_{part}"])
    for part in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle")
)


def _limb_index(parent: str, child: str) -> int:
    return LIMBS.index((JOINT_INDEX[parent], JOINT_INDEX[child]))


#: Limbs of equal length on a human body, as (right limb, left limb) indices into LIMBS.
SYMMETRIC_LIMBS: tuple[tuple[int, int], ...] = tuple(
    (_limb_index(f"{pr}{a}", f"{pr}{b}"), _limb_index(f"{pl}{a}", f"{pl}{b}"))
    for a, b in (
        ("shoulder", "elbow"),
        ("elbow", "wrist"),
        ("hip", "knee"),
        ("knee", "ankle"),
    )
    for pr, pl in (("right_", "left_"),)
)

#: The image of each joint under a left/right mirror of the body.
MIRROR_PERMUTATION: tuple[int, ...] = tuple(
    JOINT_INDEX[name.replace("right_", "@").replace("left_", "right_").replace("@", "left_")]
    for name in JOINT_NAMES
)
