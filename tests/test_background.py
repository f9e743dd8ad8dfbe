import numpy as np
import pytest

from coach_core.background import estimate_background, estimate_shift, shift_image
from coach_core.errors import InvalidInputError
from coach_core.silhouettes import BackgroundModel, extract_silhouette
from coach_core.skeleton import LIMBS

from .conftest import Rendered, render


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


@pytest.mark.parametrize("count", [3, 4, 7, 24, 25, 40])
def test_the_temporal_median_is_numpy_s(count: int):
    from coach_core.background import temporal_median

    rng = np.random.default_rng(count)
    stack = rng.integers(0, 256, size=(count, 31, 17, 3), dtype=np.uint8)
    stack[:, 0] = 0  # ties and the extremes
    stack[:, 1] = 255
    stack[: count // 2, 2] = 7
    expected = np.median(stack, axis=0).astype(np.uint8)
    assert np.array_equal(temporal_median(stack), expected)
