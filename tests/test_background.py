import numpy as np
import pytest

from coach_core.background import (
    CutDetector,
    SceneEstimate,
    channel_max,
    estimate_background,
    estimate_scene,
    estimate_shift,
    plate_like,
    shift_image,
    shot_groups,
    shot_of,
)
from coach_core.errors import InvalidInputError
from coach_core.silhouettes import BackgroundModel, extract_silhouette
from coach_core.skeleton import LIMBS

from .conftest import Rendered, another_shot, render


@pytest.mark.parametrize(("dx", "dy"), [(3.0, -2.0), (-1.5, 0.5), (0.0, 4.25)])
def test_shift_is_recovered_to_subpixel_accuracy(trial_clip: Rendered, dx: float, dy: float):
    plate = trial_clip.clip.background
    moved = shift_image(plate, dx, dy)
    found = estimate_shift(moved, plate)
    assert found == pytest.approx((dx, dy), abs=0.35)


def test_the_motionless_legs_are_removed_from_the_estimate(trial_clip: Rendered):
    truth = trial_clip.clip.background.astype(float)
    estimate, _ = estimate_background(trial_clip.frames[::2])
    median = np.median(np.asarray(trial_clip.frames[::2]), axis=0)
    error = np.abs(estimate - truth).max(axis=2)
    median_error = np.abs(median - truth).max(axis=2)
    # The plain median keeps the legs, which barely move; the estimate shows the scene there.
    pelvis_y = int(trial_clip.clip.joints[0, 8, 1])
    legs = median_error > 40
    legs[:pelvis_y] = False
    assert legs.sum() > 2000
    assert np.mean(error[legs] > 40) < 0.1
    # Elsewhere it stays the scene (sharp scenery edges move with the camera shake).
    scene = median_error <= 40
    assert np.mean(error[scene] > 40) < 0.08


def test_a_trial_s_plate_is_its_reference_s_where_their_medians_show_the_same(
    reference_clip: Rendered, trial_clip: Rendered
):
    # Reference and trial of one scene: the same clip, sampled at other frames. The trial's
    # own evidence is taken to have missed the still legs (its plate is its median), as
    # another set of samples can on a real clip, while the reference's filled them in.
    reference = estimate_scene(reference_clip.frames[::2])
    assert reference.still_athlete.sum() > 2000
    own = estimate_scene(reference_clip.frames[1::3])
    missed = SceneEstimate(own.median, own.median, np.zeros_like(own.still_athlete))
    # Something moved between the two: a bag put down in the trial, away from the athlete.
    bag = (slice(10, 40), slice(10, 50))
    missed.median[bag] = missed.plate[bag] = (20, 200, 240)
    plate = plate_like(missed, reference.plate, reference.median)
    same = channel_max(np.abs(own.median.astype(int) - reference.median).astype(np.uint8)) <= 12
    same[bag] = False
    assert same.mean() > 0.9
    np.testing.assert_array_equal(plate[same], reference.plate[same])
    np.testing.assert_array_equal(plate[~same], missed.plate[~same])
    # So the legs are gone from the trial's plate as from the reference's, and the bag stays.
    truth = reference_clip.clip.background.astype(int)
    legs = reference.still_athlete & same
    assert legs.sum() > 1500
    assert np.mean(np.abs(missed.plate[legs] - truth[legs]).max(axis=1) > 40) > 0.5
    assert np.mean(np.abs(plate[legs] - truth[legs]).max(axis=1) > 40) < 0.1
    assert np.all(plate[bag] == (20, 200, 240))
    # Another scene (the trial clip's, another seed) keeps its own plate whole.
    other = estimate_scene(trial_clip.frames[::2])
    np.testing.assert_array_equal(plate_like(other, reference.plate, reference.median), other.plate)
    # As does a plate of another size.
    np.testing.assert_array_equal(
        plate_like(missed, reference.plate[:-2], reference.median[:-2]), missed.plate
    )


def test_a_motionless_frame_stack_is_its_own_background():
    frames = render(motion="jacks", duration_s=0.2, width=120, height=160).frames
    still = [frames[0]] * 5
    estimate, person = estimate_background(still)
    np.testing.assert_array_equal(estimate, frames[0])
    assert not person.any()


def test_too_few_frames_or_wrong_shape_are_rejected(trial_clip: Rendered):
    with pytest.raises(InvalidInputError, match="at least 3 frames"):
        estimate_background(trial_clip.frames[:2])
    with pytest.raises(InvalidInputError, match="shape"):
        estimate_background(np.zeros((4, 10, 10)))


def test_silhouette_lies_on_the_athlete(trial_clip: Rendered):
    model = BackgroundModel(trial_clip.clip.background)
    frame = trial_clip.frames[30]
    silhouette = extract_silhouette(frame, model, n_points=200)
    assert 150 <= len(silhouette.points) <= 200
    assert silhouette.quality > 0.8
    joints = trial_clip.clip.joints[30]
    # Edge points lie on the drawn figure: within a limb's width of a limb of its skeleton
    # (the club, a thin line, accounts for a few more).
    a = joints[[p for p, _ in LIMBS]]
    b = joints[[c for _, c in LIMBS]]
    along = np.clip(
        ((silhouette.points[:, None] - a[None]) * (b - a)[None]).sum(axis=2)
        / ((b - a) ** 2).sum(axis=1)[None],
        0.0,
        1.0,
    )
    nearest = a[None] + along[..., None] * (b - a)[None]
    distances = np.linalg.norm(silhouette.points[:, None] - nearest, axis=2).min(axis=1)
    assert np.percentile(distances, 85) < 0.06 * silhouette.scale
    assert np.all((silhouette.orientation >= 0) & (silhouette.orientation < np.pi))


def test_a_frame_that_is_the_background_has_no_silhouette(trial_clip: Rendered):
    model = BackgroundModel(trial_clip.clip.background)
    silhouette = extract_silhouette(trial_clip.clip.background, model)
    assert silhouette.quality == 0.0
    assert len(silhouette.points) == 0


def test_a_frame_with_only_a_speck_has_no_silhouette(trial_clip: Rendered):
    # A frame that differs from the background by one speck too small to be anyone (as the
    # broken frames at the end of a cut-off clip do): no silhouette, and no error.
    model = BackgroundModel(trial_clip.clip.background)
    frame = trial_clip.clip.background.astype(int)
    frame[100:105, 100:105] += 50
    speck = np.clip(frame, 0, 255).astype(np.uint8)
    silhouette = extract_silhouette(speck, model, stabilise=False)
    assert silhouette.points.shape == (0, 2)
    assert silhouette.quality == 0.0


def test_silhouette_rejects_a_frame_of_another_size(trial_clip: Rendered):
    model = BackgroundModel(trial_clip.clip.background)
    with pytest.raises(InvalidInputError, match="does not match"):
        extract_silhouette(np.zeros((10, 10, 3), np.uint8), model)


@pytest.mark.parametrize("shares", [(0.6, 0.3), (0.3, 0.3), (-0.1, 0.5), (0.3, 1.5)])
def test_silhouette_names_shares_of_another_scene_that_are_no_range(
    trial_clip: Rendered, shares: tuple[float, float]
):
    model = BackgroundModel(trial_clip.clip.background)
    with pytest.raises(InvalidInputError, match="other_scene must be two increasing shares") as e:
        extract_silhouette(trial_clip.frames[0], model, other_scene=shares)
    assert e.value.field == "other_scene"


@pytest.mark.parametrize("count", [1, 2, 3, 4, 7, 20, 24, 25, 32, 40, 48])
def test_the_temporal_median_is_numpy_s(count: int):
    from coach_core.background import temporal_median

    rng = np.random.default_rng(count)
    stack = rng.integers(0, 256, size=(count, 31, 17, 3), dtype=np.uint8)
    stack[:, 0] = 0  # ties and the extremes
    stack[:, 1] = 255
    stack[: count // 2, 2] = 7
    expected = np.median(stack, axis=0).astype(np.uint8)
    assert np.array_equal(temporal_median(stack), expected)
    # Taken a few pixels at a time, the last piece shorter than the others.
    assert np.array_equal(temporal_median(stack, chunk=100), expected)


@pytest.fixture(scope="module")
def still_camera() -> Rendered:
    return render(motion="golf", noise=2.0, seed=2)


def another_shot_plate(rendered: Rendered) -> np.ndarray:
    """The empty scene of :func:`another_shot`."""
    frames, _ = another_shot(Rendered(rendered.clip, [rendered.clip.background]))
    return frames[0]


def test_a_cut_is_found_where_a_clip_changes_shot_and_nowhere_else(still_camera: Rendered):
    replay, _ = another_shot(still_camera)
    black = np.zeros_like(still_camera.frames[0])
    detector = CutDetector()
    for index, frame in enumerate([black, *still_camera.frames, *replay]):
        detector.add(index, frame)
    # From the black first frame to the swing, and from the swing to its replay; the swing's
    # own frames, fast downswing and all, change far less of the picture.
    assert detector.cuts == [1, 1 + len(still_camera.frames)]
    assert [
        shot_of(i, detector.cuts)
        for i in (0, 1, len(still_camera.frames), 1 + len(still_camera.frames))
    ] == [0, 1, 1, 2]


def test_the_samples_of_one_shot_are_one_group(trial_clip: Rendered):
    samples = trial_clip.frames[::8]
    assert shot_groups(samples, [0] * len(samples)) == [list(range(len(samples)))]


def test_a_cut_to_another_shot_gives_each_shot_its_group(still_camera: Rendered):
    replay, _ = another_shot(still_camera)
    # The swing, then its replay at half speed from another camera: 2/3 of the samples.
    samples = still_camera.frames[::8] + replay[::4]
    first = len(still_camera.frames[::8])
    shots = [0] * first + [1] * (len(samples) - first)
    groups = shot_groups(samples, shots)
    assert groups == [list(range(first)), list(range(first, len(samples)))]
    # Either shot's plate is the scene it shows. One plate of all the samples is the
    # majority's scene, and the first shot's frames would be cut against that.
    truths = (still_camera.clip.background, another_shot_plate(still_camera))

    def wrong(plate: np.ndarray, truth: np.ndarray) -> float:
        return float(np.mean(np.abs(plate.astype(int) - truth).max(axis=2) > 40))

    for group, truth in zip(groups, truths, strict=True):
        plate, _ = estimate_background([samples[i] for i in group])
        assert wrong(plate, truth) < 0.1
    blend, _ = estimate_background(samples)
    assert wrong(blend, truths[0]) > 0.5


def test_shots_of_one_scene_are_one_group(still_camera: Rendered):
    # The swing, an overlay over it for a while (another scene), then the swing's scene again.
    overlay, _ = another_shot(still_camera, zoom=1.0)
    frames = still_camera.frames
    samples = frames[:20:4] + overlay[20:40:4] + frames[40::4]
    shots = [0] * 5 + [1] * 5 + [2] * (len(samples) - 10)
    groups = shot_groups(samples, shots)
    assert groups == [[*range(5), *range(10, len(samples))], list(range(5, 10))]


def test_a_panning_camera_or_a_few_samples_are_no_scene_of_their_own(still_camera: Rendered):
    still = still_camera.frames[::6]
    # After a cut, a camera that tilts up all through its shot (after the ball): each sample
    # shows the scene 30 px lower than the one before, so none shares the scene of another.
    pan = [shift_image(still_camera.frames[-1], 0.0, 30.0 * (k + 1)) for k in range(8)]
    samples = still + pan
    shots = [0] * len(still) + [1] * len(pan)
    assert shot_groups(samples, shots) == [list(range(len(samples)))]
    # Two samples of another shot are too few for a scene.
    replay, _ = another_shot(still_camera)
    samples = still + replay[:2]
    assert shot_groups(samples, [0] * len(still) + [1, 1]) == [list(range(len(samples)))]
    with pytest.raises(InvalidInputError, match="one shot per sample"):
        shot_groups(samples, [0])


def _grid_sample_slow(xs: np.ndarray, ys: np.ndarray, n_points: int) -> np.ndarray:
    """The edge sampling rule, literally: the first edge pixel of every crossed cell, the cells
    in row-major order, with cells shrunk by 1.5 until enough are crossed; then an even subset."""
    if xs.size <= n_points:
        return np.arange(xs.size)
    cell = max(xs.size / (3.0 * n_points), 1.0)
    while True:
        firsts: dict[tuple[int, int], int] = {}
        for i, (x, y) in enumerate(zip(xs.tolist(), ys.tolist(), strict=True)):
            firsts.setdefault((int(y // cell), int(x // cell)), i)
        first = np.array([firsts[key] for key in sorted(firsts)])
        if first.size >= n_points or cell <= 1.0:
            break
        cell = max(cell / 1.5, 1.0)
    if first.size > n_points:
        first = first[np.linspace(0, first.size - 1, n_points).round().astype(np.intp)]
    return np.sort(first)


@pytest.mark.parametrize("seed", range(5))
def test_edge_points_are_sampled_one_per_cell_as_the_rule_says(seed: int):
    from coach_core.silhouettes import _grid_sample

    rng = np.random.default_rng(seed)
    edges = rng.random((rng.integers(20, 200), rng.integers(20, 200))) < rng.uniform(0.02, 0.3)
    ys, xs = np.nonzero(edges)
    for n_points in (8, 50, 200):
        assert np.array_equal(_grid_sample(xs, ys, n_points), _grid_sample_slow(xs, ys, n_points))
