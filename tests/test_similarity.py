import numpy as np
import pytest

from coach_core.errors import InvalidInputError
from coach_core.similarity import (
    characteristic_triples,
    classical_mds,
    compare_to_references,
    dissimilarity_matrix,
    likeness,
    motion_dissimilarity,
    order_type,
    order_type_distance,
    pose_dissimilarity,
    qualitative_cost,
    rank_inconsistency,
    similarity_fit,
)
from coach_core.synthetic import SwingParams, render_clip


def rotation(angle: float) -> np.ndarray:
    return np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])


def test_the_worked_rank_inconsistency_example_gives_two_thirds():
    a1 = np.array([[0, 4, 7], [4, 0, 5], [7, 5, 0]], dtype=float)
    a2 = np.array([[0, 5, 3], [5, 0, 6], [3, 6, 0]], dtype=float)
    assert rank_inconsistency(a1, a2) == pytest.approx(2 / 3)
    assert rank_inconsistency(a1, a1) == 0.0
    assert rank_inconsistency(a1, 10 * a1 + 3) == 0.0  # only the order of distances counts


def test_rank_inconsistency_agrees_with_a_literal_count():
    rng = np.random.default_rng(0)
    for n in (4, 6):
        x, y = rng.random((n, n)), rng.random((n, n))
        a, b = x + x.T, y + y.T
        np.fill_diagonal(a, 0)
        np.fill_diagonal(b, 0)
        pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
        bad = total = 0
        for p in range(len(pairs)):
            for q in range(p + 1, len(pairs)):
                (i, j), (k, m) = pairs[p], pairs[q]
                total += 1
                bad += (a[i, j] - a[k, m]) * (b[i, j] - b[k, m]) < 0
        assert rank_inconsistency(a, b) == pytest.approx(bad / total)


def test_rank_inconsistency_rejects_bad_shapes():
    with pytest.raises(InvalidInputError, match="square"):
        rank_inconsistency(np.zeros((3, 3)), np.zeros((4, 4)))
    with pytest.raises(InvalidInputError, match="at least 3"):
        rank_inconsistency(np.zeros((2, 2)), np.zeros((2, 2)))


def test_similarity_fit_recovers_a_known_transform():
    rng = np.random.default_rng(1)
    b = rng.normal(size=(15, 2))
    a = 2.5 * b @ rotation(0.7).T + [3.0, -1.0]
    scale, rot, shift = similarity_fit(a, b)
    assert scale == pytest.approx(2.5)
    np.testing.assert_allclose(rot, rotation(0.7), atol=1e-12)
    np.testing.assert_allclose(shift, [3.0, -1.0], atol=1e-12)


def test_pose_dissimilarity_is_invariant_to_translation_rotation_and_scale():
    rng = np.random.default_rng(2)
    a = rng.normal(size=(15, 2))
    b = a + 0.1 * rng.normal(size=(15, 2))
    base = pose_dissimilarity(a, b)
    assert base > 0
    moved = 3.0 * b @ rotation(-1.1).T + [40.0, 7.0]
    assert pose_dissimilarity(a, moved) == pytest.approx(base, rel=1e-10)
    assert pose_dissimilarity(0.2 * a @ rotation(2.0).T, b) == pytest.approx(base, rel=1e-10)
    assert pose_dissimilarity(b, a) == pytest.approx(base, rel=1e-10)
    assert pose_dissimilarity(a, 5 * a @ rotation(0.3).T) == pytest.approx(0.0, abs=1e-12)
    # A mirror image is not a similarity transform.
    assert pose_dissimilarity(a, a * [-1.0, 1.0]) > 0.1


def test_classical_mds_recovers_a_planar_configuration():
    rng = np.random.default_rng(3)
    points = rng.normal(size=(8, 2)) * [5.0, 2.0]
    distances = np.linalg.norm(points[:, None] - points[None], axis=2)
    embedded = classical_mds(distances)
    recovered = np.linalg.norm(embedded[:, None] - embedded[None], axis=2)
    np.testing.assert_allclose(recovered, distances, atol=1e-9)


def test_dissimilarity_matrix_is_symmetric_with_zero_diagonal():
    rng = np.random.default_rng(4)
    poses = [rng.normal(size=(15, 2)) for _ in range(5)]
    matrix = dissimilarity_matrix(poses, pose_dissimilarity)
    np.testing.assert_array_equal(matrix, matrix.T)
    np.testing.assert_array_equal(np.diag(matrix), 0.0)
    assert matrix[0, 1] == pose_dissimilarity(poses[0], poses[1])


def test_order_type_of_hand_made_points():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    # Triples (0,1,2), (0,1,3), (0,2,3), (1,2,3) all turn the same way around a square.
    np.testing.assert_array_equal(order_type(square), [1, 1, 1, 1])
    flipped = square * [1.0, -1.0]
    np.testing.assert_array_equal(order_type(flipped), [-1, -1, -1, -1])
    assert order_type_distance(square, flipped) == 8.0  # eq. 5.7: |1 - (-1)| per triple
    assert order_type_distance(square, 3 * square + 2) == 0.0


def test_characteristic_triples_and_qualitative_cost():
    rng = np.random.default_rng(5)
    base = rng.normal(size=(15, 2))
    training = [base + 0.01 * rng.normal(size=(15, 2)) for _ in range(4)]
    keep = characteristic_triples(training)
    assert keep.size > 400  # nearly all of the 455 triples agree among near-identical shapes
    assert qualitative_cost(training[0], training) == 0.0
    assert qualitative_cost(base * [-1.0, 1.0], training) > 0.0


def _swing(top: float, tempo: float = 1.0) -> np.ndarray:
    swing = SwingParams(top_angle=top, backswing_s=0.75 * tempo, downswing_s=0.25 * tempo)
    return render_clip("golf", swing=swing, keep_frames=False)[0].joints


def test_motion_dissimilarity_ignores_tempo_and_playback_speed():
    a = _swing(165.0)
    slower = _swing(165.0, tempo=1.4)
    higher = _swing(120.0)
    same_shape, _ = motion_dissimilarity(a, slower)
    other_shape, _ = motion_dissimilarity(a, higher)
    assert same_shape < 0.2 * other_shape


def test_compare_ranks_references_and_names_the_arms():
    trial = _swing(150.0)
    references = {"high": _swing(170.0), "low": _swing(120.0), "close": _swing(148.0)}
    result = compare_to_references(trial, references)
    assert result.ranking[0][0] == "close"
    assert result.rank == 1
    top_joints = list(result.difference.joints)[:2]
    assert set(top_joints) <= {"right_wrist", "left_wrist", "right_elbow", "left_elbow"}
    qualitative = compare_to_references(trial, references, measure="order-type")
    assert qualitative.ranking[-1][0] in ("high", "low")
    with pytest.raises(InvalidInputError, match="measure"):
        compare_to_references(trial, references, measure="cosine")


def test_bank_dissimilarities_agree_with_the_pairwise_measure():
    from coach_core.similarity import bank_dissimilarities, shape_vector

    rng = np.random.default_rng(9)
    query = rng.normal(size=(15, 2))
    shapes = [query + s * rng.normal(size=(15, 2)) for s in (0.0, 0.05, 0.2, 1.0)]
    shapes.append(3.0 * query @ rotation(0.4).T + [5.0, 1.0])
    bank = np.stack([shape_vector(s) for s in shapes])
    fast = bank_dissimilarities(query, bank)
    slow = [pose_dissimilarity(query, s) for s in shapes]
    np.testing.assert_allclose(fast, slow, atol=1e-12)
    assert fast[0] == pytest.approx(0.0, abs=1e-12)
    assert fast[-1] == pytest.approx(0.0, abs=1e-12)


def test_motion_signature_removes_tempo():
    from coach_core.similarity import motion_signature

    def signature(top: float, tempo: float) -> np.ndarray:
        swing = SwingParams(top_angle=top, backswing_s=0.75 * tempo, downswing_s=0.25 * tempo)
        events = swing.events_s()
        marks = [events[n] * 30.0 for n in ("address", "top", "impact", "finish")]
        return motion_signature(_swing(top, tempo), marks)

    same = pose_dissimilarity(signature(160.0, 1.0), signature(160.0, 1.4))
    other = pose_dissimilarity(signature(160.0, 1.0), signature(120.0, 1.0))
    # (the synthetic follow-through leaves impact at a tempo-dependent speed, so not quite 0)
    assert same < 0.2 * other
    with pytest.raises(InvalidInputError, match="ascending"):
        motion_signature(_swing(160.0), [10.0, 5.0, 20.0, 30.0])


def test_likeness_reads_the_distance_on_a_scale_of_a_hundred():
    rng = np.random.default_rng(3)
    pose = rng.normal(size=(15, 2))
    moved = 2.5 * pose @ rotation(0.7).T + [40.0, -3.0]
    assert likeness(pose_dissimilarity(pose, moved)) == pytest.approx(100.0)
    # The root of eq. 6.1 is the joints' RMS miss as a share of the pose's size.
    assert likeness(0.15**2) == pytest.approx(85.0)
    assert likeness(1.0) == pytest.approx(0.0)
    assert likeness(0.3, "order-type") == pytest.approx(70.0)
    # Farther is less alike.
    nearer = pose + 0.05 * rng.normal(size=pose.shape)
    farther = pose + 0.3 * rng.normal(size=pose.shape)
    assert likeness(pose_dissimilarity(pose, nearer)) > likeness(pose_dissimilarity(pose, farther))
