import numpy as np
import pytest

from coach_core.errors import InvalidInputError
from coach_core.joint_transfer import (
    MODELS,
    apply_homography,
    fit_affine,
    fit_homography,
    transfer_joints,
)

KNOWN = np.array([[1.1, 0.05, 12.0], [-0.08, 0.95, -7.0], [2e-4, -1e-4, 1.0]])


def test_homography_recovers_a_known_projective_map():
    rng = np.random.default_rng(0)
    src = rng.uniform(0, 300, size=(20, 2))
    dst = apply_homography(KNOWN, src)
    np.testing.assert_allclose(fit_homography(src, dst), KNOWN, rtol=1e-8, atol=1e-10)


def test_homography_from_exactly_four_points():
    src = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 80.0], [0.0, 80.0]])
    dst = apply_homography(KNOWN, src)
    np.testing.assert_allclose(apply_homography(fit_homography(src, dst), src), dst, atol=1e-8)


def test_weighted_fit_ignores_zero_weight_outliers():
    rng = np.random.default_rng(1)
    src = rng.uniform(0, 300, size=(30, 2))
    dst = apply_homography(KNOWN, src)
    dst[:5] += 50.0
    weights = np.ones(30)
    weights[:5] = 0.0
    np.testing.assert_allclose(fit_homography(src, dst, weights), KNOWN, rtol=1e-7, atol=1e-9)


def test_affine_fit_is_exact_on_affine_data():
    rng = np.random.default_rng(2)
    src = rng.uniform(0, 100, size=(10, 2))
    affine = np.array([[0.9, 0.2, 5.0], [-0.1, 1.2, -3.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(fit_affine(src, apply_homography(affine, src)), affine, atol=1e-10)


def test_fit_homography_rejects_bad_input():
    with pytest.raises(InvalidInputError, match="at least 4"):
        fit_homography(np.zeros((3, 2)), np.zeros((3, 2)))
    with pytest.raises(InvalidInputError, match="shape"):
        fit_homography(np.zeros((5, 2)), np.zeros((6, 2)))


def test_transfer_carries_joints_through_a_local_projective_map():
    rng = np.random.default_rng(3)
    key_points = rng.uniform(50, 350, size=(200, 2))
    frame_points = apply_homography(KNOWN, key_points)
    joints = np.array([[200.0, 200.0], [120.0, 300.0], [np.nan, np.nan]])
    moved = transfer_joints(joints, key_points, frame_points, scale=300.0)
    np.testing.assert_allclose(moved.positions[:2], apply_homography(KNOWN, joints[:2]), atol=1e-6)
    assert [MODELS[m] for m in moved.model] == ["homography", "homography", "none"]
    assert np.all(moved.confidence[:2] > 0.9)
    assert moved.confidence[2] == 0.0
    assert np.all(np.isnan(moved.positions[2]))


def test_joint_far_from_every_silhouette_point_is_undecidable():
    rng = np.random.default_rng(4)
    key_points = rng.uniform(0, 50, size=(100, 2))
    moved = transfer_joints(np.array([[400.0, 400.0]]), key_points, key_points + 3.0, 300.0)
    assert MODELS[moved.model[0]] == "none"
    assert np.isnan(moved.positions[0]).all()
    assert moved.confidence[0] == 0.0


def test_few_neighbours_fall_back_to_simpler_maps():
    key_points = np.array([[100.0, 100.0], [104.0, 100.0], [100.0, 104.0], [104.0, 105.0]])
    moved = transfer_joints(np.array([[102.0, 102.0]]), key_points, key_points + [5.0, -2.0], 100.0)
    assert MODELS[moved.model[0]] in ("affine", "translation")
    np.testing.assert_allclose(moved.positions[0], [107.0, 100.0], atol=1e-6)


def test_batched_homographies_are_the_single_fits_of_each_weight_row():
    from coach_core.joint_transfer import _batched_homographies

    rng = np.random.default_rng(3)
    for _ in range(20):
        k = int(rng.integers(20, 300))
        src = rng.uniform(0, 640, (k, 2))
        true = np.eye(3) + rng.normal(scale=[[0.05, 0.05, 20], [0.05, 0.05, 20], [1e-4, 1e-4, 0]])
        dst = apply_homography(true, src) + rng.normal(scale=2.0, size=(k, 2))
        centres = rng.uniform(100, 540, (13, 2))
        weights = np.exp(-0.5 * ((src[None] - centres[:, None]) ** 2).sum(axis=2) / 80.0**2)
        weights[weights < 0.02] = 0.0
        weights = weights[(weights > 0).sum(axis=1) >= 8]
        batched = _batched_homographies(src, dst, weights)
        for row, h in zip(weights, batched, strict=True):
            single = fit_homography(src[row > 0], dst[row > 0], row[row > 0])
            np.testing.assert_allclose(
                apply_homography(h, src), apply_homography(single, src), atol=1e-6
            )


def test_batched_homographies_hold_for_a_tight_cluster_in_a_wide_set():
    from coach_core.joint_transfer import _batched_homographies

    rng = np.random.default_rng(5)
    for ratio in (8, 100, 1000, 10_000):
        wide = rng.uniform(0, 640, (150, 2))
        tight = rng.uniform(200, 440, 2) + rng.normal(scale=640 / ratio / 2, size=(30, 2))
        src = np.vstack([wide, tight])
        true = np.eye(3) + rng.normal(scale=[[0.02, 0.02, 5], [0.02, 0.02, 5], [1e-5, 1e-5, 0]])
        dst = apply_homography(true, src) + rng.normal(scale=0.5, size=src.shape)
        weights = np.zeros((1, len(src)))
        weights[0, 150:] = 1.0
        batched = apply_homography(_batched_homographies(src, dst, weights)[0], tight)
        single = apply_homography(fit_homography(tight, dst[150:]), tight)
        np.testing.assert_allclose(batched, single, atol=1e-6, err_msg=f"spread ratio {ratio}")
