import numpy as np
import pytest

from coach_core.shape_matching import (
    MatchWeights,
    SilhouetteDescriptor,
    eq72_distance,
    greedy_match,
    match_silhouettes,
    point_costs,
    shape_context,
)
from coach_core.silhouettes import Silhouette


def greedy_match_slow(costs: np.ndarray, threshold: float) -> list[tuple[int, int]]:
    """The four steps of thesis 7.1, literally."""
    d = costs.astype(float).copy()
    pairs = []
    while True:
        r, c = np.unravel_index(np.argmin(d), d.shape)
        s = d[r, c]
        if not np.isfinite(s) or s > threshold:
            return pairs
        pairs.append((int(r), int(c)))
        d[r, :] = np.inf
        d[:, c] = np.inf


def test_greedy_match_on_a_hand_made_matrix():
    costs = np.array(
        [
            [0.1, 0.5, 0.9],
            [0.2, 0.3, 0.8],
            [0.7, 0.6, 0.95],
        ]
    )
    rows, cols = greedy_match(costs, threshold=0.9)
    # 0.1 takes (0, 0); 0.2 and 0.5 are struck out; 0.3 takes (1, 1); then 0.95 > 0.9 stops
    # before (2, 2), as do all of row 2's free entries.
    assert list(zip(rows.tolist(), cols.tolist(), strict=True)) == [(0, 0), (1, 1)]
    rows, cols = greedy_match(costs, threshold=1.0)
    assert list(zip(rows.tolist(), cols.tolist(), strict=True)) == [(0, 0), (1, 1), (2, 2)]
    rows, _ = greedy_match(costs, threshold=0.05)
    assert rows.size == 0


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("shape", [(7, 7), (12, 5), (5, 12), (40, 55), (200, 180)])
def test_greedy_match_agrees_with_the_literal_procedure(seed: int, shape: tuple[int, int]):
    rng = np.random.default_rng(seed)
    costs = rng.random(shape)
    threshold = float(rng.uniform(0.3, 1.0))
    rows, cols = greedy_match(costs, threshold)
    assert list(zip(rows.tolist(), cols.tolist(), strict=True)) == greedy_match_slow(
        costs, threshold
    )


@pytest.mark.parametrize("seed", range(4))
def test_greedy_match_takes_the_literal_procedure_s_pairs_when_costs_tie(seed: int):
    # Costs in quarters, some missing: many ties, which the procedure breaks in row-major
    # order; the pairs are the same, whatever order equal costs come in.
    rng = np.random.default_rng(seed)
    for _ in range(50):
        costs = rng.integers(0, 5, size=tuple(rng.integers(1, 15, size=2))) / 4.0
        costs[rng.random(costs.shape) < 0.2] = np.nan
        threshold = float(rng.uniform(0.0, 1.2))
        rows, cols = greedy_match(costs, threshold)
        literal = greedy_match_slow(np.where(np.isnan(costs), np.inf, costs), threshold)
        assert sorted(zip(rows.tolist(), cols.tolist(), strict=True)) == sorted(literal)
        assert np.all(np.diff(costs[rows, cols]) >= 0)


def test_eq72_hand_computed():
    p = np.array([[0.0, 0.0], [1.0, 0.0], [5.0, 5.0]])
    q = np.array([[0.0, 1.0], [1.0, 0.5], [9.0, 9.0], [8.0, 8.0]])
    rows, cols = np.array([0, 1]), np.array([0, 1])
    distance, alpha = eq72_distance(p, q, rows, cols)
    # 7 points, 4 matched, 3 unmatched: the thesis's alpha = 3 / 4; matched distances 1 + 0.5.
    assert alpha == pytest.approx(0.75)
    assert distance == pytest.approx(0.75 * 1.5)
    distance, alpha = eq72_distance(p, q, rows, cols, alpha_offset=1.0)
    assert alpha == pytest.approx(1.75)
    assert distance == pytest.approx(1.75 * 1.5)
    assert eq72_distance(p, q, np.array([], int), np.array([], int))[0] == np.inf


def _silhouette(points: np.ndarray, scale: float = 1.0) -> SilhouetteDescriptor:
    orientation = np.mod(np.arange(len(points)) * 0.37, np.pi)
    centre = np.median(points, axis=0)
    return SilhouetteDescriptor.of(Silhouette(points, orientation, centre, scale, 1.0))


def _shape_context_slowly(points: np.ndarray, n_radial: int = 5, n_angular: int = 12) -> np.ndarray:
    """Shape contexts by their definition: for every point, a loop over every other point."""
    n = len(points)
    distances = [np.hypot(*(points[j] - points[i])) for i in range(n) for j in range(n) if i != j]
    mean = float(np.mean(distances))
    edges = np.logspace(np.log10(0.125), np.log10(2.0), n_radial)
    out = np.zeros((n, n_radial * n_angular))
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            dx, dy = points[j] - points[i]
            ring = int(np.searchsorted(edges, np.hypot(dx, dy) / mean))
            sector = int((np.arctan2(dy, dx) + np.pi) / (2 * np.pi) * n_angular) % n_angular
            if ring < n_radial:
                out[i, ring * n_angular + sector] += 1
    totals = out.sum(axis=1, keepdims=True)
    return np.sqrt(np.divide(out, totals, out=out, where=totals > 0))


@pytest.mark.parametrize("n_angular", [12, 8, 7])
def test_shape_context_measuring_each_pair_once_counts_as_the_definition(n_angular: int):
    rng = np.random.default_rng(11)
    sets = [rng.normal(size=(n, 2)) * [1.0, 2.5] for n in (2, 3, 40, 150)]
    # Edge pixels normalised as a silhouette's are: many pairs lie at 45 degrees, on the edge
    # of a sector when the sectors are a multiple of eight.
    pixels = rng.integers(0, 60, size=(120, 2)).astype(float)
    sets.append((pixels - np.median(pixels, axis=0)) / 57.0)
    # Repeated points: each lies at a zero offset from its twin, from either end.
    sets.append(np.array([[0.0, 0.0], [1.0, 2.0], [1.0, 2.0], [-3.0, 0.5]]))
    for points in sets:
        np.testing.assert_array_equal(
            shape_context(points, n_angular=n_angular),
            _shape_context_slowly(points, n_angular=n_angular),
        )


def test_shape_context_is_invariant_to_translation_and_scale():
    rng = np.random.default_rng(3)
    points = rng.normal(size=(60, 2))
    base = shape_context(points)
    np.testing.assert_allclose(shape_context(points * 3.5 + [10.0, -4.0]), base, atol=1e-12)
    rows_sum = (base**2).sum(axis=1)
    np.testing.assert_allclose(rows_sum, 1.0)


def _point_cost_slowly(
    a: SilhouetteDescriptor, b: SilhouetteDescriptor, i: int, j: int, weights: MatchWeights
) -> float:
    """One pair's cost by its definition: the shape contexts' cosine, the points' distance and
    the edges' angle, each term on its own."""
    shape = 1.0 - float(np.dot(a.context[i], b.context[j]))
    position = float(np.hypot(*(a.normalised[i] - b.normalised[j])))
    angle = a.silhouette.orientation[i] - b.silhouette.orientation[j]
    return (
        weights.shape * shape
        + weights.position * position
        + weights.orientation * (1.0 - np.cos(2.0 * angle)) / 2.0
    )


@pytest.mark.parametrize("weights", [MatchWeights(), MatchWeights(0.5, 3.0, 1.0)])
def test_point_costs_are_each_pair_s_cost_by_its_definition(weights: MatchWeights):
    rng = np.random.default_rng(17)
    a = _silhouette(rng.normal(size=(70, 2)) * [1.0, 2.0], scale=2.0)
    b = _silhouette(rng.normal(size=(55, 2)) * [1.2, 1.8] + 0.3, scale=2.0)
    # Points of b on points of a: squared distances of nil, which rounding can take below zero
    # (NaN distances, were they not clipped).
    b.normalised[:30] = a.normalised[:30]
    costs = point_costs(a, b, weights)
    assert costs.shape == (70, 55)
    slow = np.array(
        [[_point_cost_slowly(a, b, i, j, weights) for j in range(55)] for i in range(70)]
    )
    # Distances from |p|^2 + |q|^2 - 2 p.q keep rounding of sqrt(eps) |p|: about 1e-7 here.
    np.testing.assert_allclose(costs, slow, rtol=0, atol=1e-6)


def test_identical_silhouettes_match_completely_at_zero_distance():
    rng = np.random.default_rng(5)
    a = _silhouette(rng.normal(size=(80, 2)))
    match = match_silhouettes(a, a)
    assert match.rows.size == 80
    np.testing.assert_array_equal(match.rows, match.cols)
    assert match.distance == 0.0


def test_a_moved_and_scaled_silhouette_matches_itself_point_for_point():
    rng = np.random.default_rng(6)
    points = rng.normal(size=(80, 2)) * 40
    a = _silhouette(points, scale=100.0)
    b = _silhouette(points * 1.5 + [200.0, 50.0], scale=150.0)
    match = match_silhouettes(a, b)
    assert match.rows.size == 80
    np.testing.assert_array_equal(match.rows, match.cols)
    assert match.distance == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("alpha_offset", [0.0, 1.0])
def test_distance_grows_with_deformation(alpha_offset: float):
    rng = np.random.default_rng(7)
    points = rng.normal(size=(100, 2)) * 30
    a = _silhouette(points, 100.0)
    distances = []
    for amount in (0.0, 3.0, 8.0, 20.0, 40.0):
        moved = points.copy()
        moved[:50] += [amount, 0.0]
        match = match_silhouettes(a, _silhouette(moved, 100.0), alpha_offset=alpha_offset)
        distances.append(match.distance)
    assert distances == sorted(distances)
    assert distances[0] == 0.0
    assert distances[-1] > 0.0


def test_thesis_alpha_is_blind_while_every_point_matches():
    rng = np.random.default_rng(8)
    points = rng.normal(size=(100, 2)) * 30
    moved = points.copy()
    moved[:50] += [3.0, 0.0]
    a, b = _silhouette(points, 100.0), _silhouette(moved, 100.0)
    assert match_silhouettes(a, b).rows.size == 100
    assert match_silhouettes(a, b).distance == 0.0
    assert match_silhouettes(a, b, alpha_offset=1.0).distance > 0.0


def test_edge_orientation_is_the_sobel_gradient_direction():
    from coach_core.silhouettes import _orientation_at

    rng = np.random.default_rng(0)
    grey = rng.integers(0, 256, (40, 40)).astype(np.uint8)
    ys, xs = np.mgrid[1:39, 1:39]
    found = _orientation_at(grey, xs.ravel(), ys.ravel())
    f = grey.astype(float)
    gx = (f[:-2, 2:] + 2 * f[1:-1, 2:] + f[2:, 2:]) - (f[:-2, :-2] + 2 * f[1:-1, :-2] + f[2:, :-2])
    gy = (f[2:, :-2] + 2 * f[2:, 1:-1] + f[2:, 2:]) - (f[:-2, :-2] + 2 * f[:-2, 1:-1] + f[:-2, 2:])
    expected = np.mod(np.arctan2(gy, gx), np.pi).ravel()
    gap = np.abs(found - expected)
    assert np.minimum(gap, np.pi - gap).max() < 1e-9
