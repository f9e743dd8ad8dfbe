from coach_core.skeleton import (
    JOINT_NAMES,
    LIMBS,
    MIRROR_PERMUTATION,
    N_JOINTS,
    SYMMETRIC_JOINTS,
    SYMMETRIC_LIMBS,
)


def test_joint_order_is_the_documented_one():
    assert JOINT_NAMES == (
        "head", "neck", "right_shoulder", "right_elbow", "right_wrist", "left_shoulder",
        "left_elbow", "left_wrist", "pelvis", "right_hip", "right_knee", "right_ankle",
        "left_hip", "left_knee", "left_ankle",
    )  # fmt: skip
    assert N_JOINTS == 15


def test_limbs_form_a_tree_over_all_joints():
    assert len(LIMBS) == N_JOINTS - 1
    children = {child for _, child in LIMBS}
    assert children == set(range(N_JOINTS)) - {JOINT_NAMES.index("pelvis")}


def test_mirror_swaps_sides_and_is_an_involution():
    for right, left in SYMMETRIC_JOINTS:
        assert MIRROR_PERMUTATION[right] == left
        assert MIRROR_PERMUTATION[left] == right
    assert all(MIRROR_PERMUTATION[MIRROR_PERMUTATION[i]] == i for i in range(N_JOINTS))


def test_symmetric_limbs_pair_right_with_left():
    for right, left in SYMMETRIC_LIMBS:
        assert JOINT_NAMES[LIMBS[right][1]].startswith("right_")
        assert JOINT_NAMES[LIMBS[left][1]].startswith("left_")
        assert JOINT_NAMES[LIMBS[right][1]][6:] == JOINT_NAMES[LIMBS[left][1]][5:]
