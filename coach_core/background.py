"""Background plates estimated from the clip itself.

A plain temporal median keeps whatever does not move, and a golfer's legs barely move: they would
become part of the "background" and their edges would be subtracted away. So the median is only
the first step. Pixels that move at some point in the clip give a colour model of the athlete;
pixels of the median that are far likelier under that model than under the scene's own colours,
and that touch the moving region, are taken to be the athlete standing still. They are removed
from the plate and filled in from the surrounding scene (inpainting).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import NamedTuple

import cv2
import numpy as np
from numpy.typing import NDArray

from .errors import InvalidInputError

Image = NDArray[np.uint8]


class SceneEstimate(NamedTuple):
    """What :func:`estimate_scene` makes of a clip's samples."""

    #: The samples' temporal median (after registration): the scene, with whatever of the
    #: athlete stood still through the samples.
    median: Image
    #: The median with the athlete standing still in it filled in from the scene around.
    plate: Image
    #: The pixels filled in.
    still_athlete: NDArray[np.bool_]


def channel_max(image: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """Largest of the three channels of an image of shape (height, width, 3): OpenCV's
    element-wise maximum over its planes, much faster than ``image.max(axis=-1)``."""
    planes = cv2.split(np.ascontiguousarray(image))
    largest: NDArray[np.uint8] = cv2.max(planes[0], planes[1])
    cv2.max(largest, planes[2], dst=largest)
    return largest


def abs_diff_max(stack: NDArray[np.uint8], reference: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """Per pixel, the largest absolute channel difference between ``stack`` (one image of
    shape (height, width, 3) or several, (n, height, width, 3)) and the image ``reference``,
    of shape (height, width) or (n, height, width) as ``stack`` is. Taken one image at a time,
    so that no difference of the whole stack is held at once."""
    images = np.ascontiguousarray(stack).reshape((-1, *reference.shape))
    reference = np.ascontiguousarray(reference)
    largest = np.empty(images.shape[:-1], np.uint8)
    for image, out in zip(images, largest, strict=True):
        out[...] = channel_max(cv2.absdiff(image, reference))
    return largest.reshape(stack.shape[:-1])


def _colour_index(pixels: NDArray[np.uint8], bins: int) -> NDArray[np.intp]:
    quant = (pixels.astype(np.intp) * bins) // 256
    return (quant[..., 0] * bins + quant[..., 1]) * bins + quant[..., 2]


class ShiftEstimator:
    """Camera translation of frames against one reference image (see :func:`estimate_shift`).

    Everything about the reference (its grey levels at the working scale, the static-scene
    weights, the window) is prepared once, so each frame costs one phase correlation.
    """

    def __init__(
        self, reference: Image, static_mask: NDArray[np.bool_] | None = None, *, max_side: int = 320
    ) -> None:
        grey = cv2.cvtColor(reference, cv2.COLOR_BGR2GRAY)
        weight = None if static_mask is None else static_mask.astype(np.float32)
        self.levels = 0
        while max(grey.shape) > 2 * max_side:
            grey = cv2.pyrDown(grey)
            if weight is not None:
                weight = cv2.pyrDown(weight)
            self.levels += 1
        self.weight = weight
        self.weight_sum = 1.0 if weight is None else max(float(weight.sum()), 1.0)
        self.reference = self._prepare(grey)
        self.window = cv2.createHanningWindow((grey.shape[1], grey.shape[0]), cv2.CV_32F)

    def _prepare(self, grey: NDArray[np.uint8]) -> NDArray[np.float32]:
        values = grey.astype(np.float32)
        if self.weight is None:
            return values
        mean = float((values * self.weight).sum()) / self.weight_sum
        return np.asarray((values - mean) * self.weight, dtype=np.float32)

    def __call__(self, frame: Image) -> tuple[float, float]:
        grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        for _ in range(self.levels):
            grey = cv2.pyrDown(grey)
        (dx, dy), _ = cv2.phaseCorrelate(self.reference, self._prepare(grey), self.window)
        factor = 2**self.levels
        return float(dx) * factor, float(dy) * factor


def estimate_shift(
    frame: Image,
    reference: Image,
    static_mask: NDArray[np.bool_] | None = None,
    *,
    max_side: int = 320,
) -> tuple[float, float]:
    """Camera translation ``(dx, dy)`` in pixels that takes ``reference`` onto ``frame``.

    Phone clips on a tripod still drift by a few pixels (wind, touch, stabilisation); uncorrected,
    every background edge would survive subtraction. Phase correlation of the two images, with
    the region the athlete moves through blanked out by ``static_mask`` (True where the scene is
    static), gives the shift to sub-pixel accuracy. Images larger than twice ``max_side``
    are halved (repeatedly) first: drift is a few pixels, and a quarter of the pixels find it.
    """
    return ShiftEstimator(reference, static_mask, max_side=max_side)(frame)


def shift_image(image: Image, dx: float, dy: float) -> Image:
    """Translate ``image`` by ``(dx, dy)`` pixels, replicating the border."""
    if dx == 0.0 and dy == 0.0:
        return image
    matrix = np.array([[1, 0, dx], [0, 1, dy]], dtype=np.float32)
    shifted: Image = cv2.warpAffine(
        image, matrix, (image.shape[1], image.shape[0]), borderMode=cv2.BORDER_REPLICATE
    )
    return shifted


def estimate_background(
    frames: Sequence[Image] | NDArray[np.uint8],
) -> tuple[Image, NDArray[np.bool_]]:
    """The empty scene behind an athlete, and the pixels of the athlete standing still that
    were filled in: :func:`estimate_scene`'s plate and ``still_athlete``, with its defaults."""
    estimate = estimate_scene(frames)
    return estimate.plate, estimate.still_athlete


def estimate_scene(
    frames: Sequence[Image] | NDArray[np.uint8],
    *,
    motion_threshold: float = 30.0,
    min_motion_frames: int = 1,
    colour_bins: int = 12,
    likelihood_ratio: float = 8.0,
    inpaint_radius: int = 7,
    stabilise: bool = True,
    rare_colour: float = 0.02,
    max_shift: float = 0.03,
    foreign_share: float = 0.5,
    min_moving_share: float = 0.0005,
    blob_share: float = 0.2,
    stand_pad: float = 0.25,
    legs_percentiles: tuple[float, float] = (15.0, 85.0),
    legs_pad: float = 0.25,
    rare_bins: int = 8,
    min_scene_pixels: int = 500,
) -> SceneEstimate:
    """Estimate the empty scene behind an athlete from frames of the clip.

    Parameters
    ----------
    frames : sequence of ndarray of shape (height, width, 3), or ndarray (n, height, width, 3)
        BGR frames sampled across the clip (20 to 60 spread over the whole clip is plenty).
    motion_threshold : float
        Grey-level difference from the median that counts as motion.
    min_motion_frames : int
        A pixel must move in this many sampled frames to count as moving (rejects noise).
    colour_bins : int
        Bins per colour channel of the athlete and scene colour histograms.
    likelihood_ratio : float
        How much likelier a static pixel's colour must be under the athlete's model than under the
        scene's for the pixel to be taken as the athlete standing still.
    inpaint_radius : int
        Radius in pixels of the inpainting neighbourhood.
    rare_colour : float
        A colour holding less than ``rare_colour`` times a uniform share of the scene's pixels
        (on ``rare_bins`` smoothed bins per channel) is foreign to the scene: where legs stand
        it is taken as the athlete. 0 disables this.
    stabilise : bool
        Register the frames onto each other first (camera drift of a few pixels).
    max_shift : float
        Largest drift registered, as a share of the frame's longer side.
    foreign_share : float
        A sample differing from the others' median over more than this share of its pixels is
        not of the scene (an overlay, a cut to another shot, a phone's control panel in a
        screen recording) and is left out, as long as such samples are a minority.
    min_moving_share : float
        The athlete is seen moving only where the largest moving region covers at least this
        share of the frame; otherwise the median is the plate as it is.
    blob_share : float
        Moving regions of at least this share of the largest one's area are the athlete too;
        smaller ones are compression flicker and camera jitter on high-contrast scenery.
    stand_pad : float
        The athlete may stand still up to this share of the moving region's width beyond it,
        on either side (and anywhere below it, down to the ground).
    legs_percentiles : (float, float)
        Percentiles of the columns of the moving region's lower half between which the legs
        stand (a club or racket sweeps far wider than the legs ever stand).
    legs_pad : float
        The legs may stand up to this share of the width between those columns beyond them,
        on either side.
    rare_bins : int
        Bins per colour channel of the scene's colours that ``rare_colour`` is judged on.
    min_scene_pixels : int
        Least number of the scene's pixels away from the legs for its colours to tell a rare
        one; with fewer, ``rare_colour`` is not applied.

    Returns
    -------
    SceneEstimate
        The median, the plate (the median with the motionless athlete replaced by
        inpainting) and the pixels replaced.
    """
    stack = np.asarray(frames)
    if stack.ndim != 4 or stack.shape[-1] != 3:
        raise InvalidInputError(
            f"frames must have shape (n, height, width, 3), got {stack.shape}", field="frames"
        )
    if stack.shape[0] < 3:
        raise InvalidInputError(
            f"at least 3 frames are needed to estimate a background, got {stack.shape[0]}",
            field="frames",
        )
    if not 0.0 <= legs_percentiles[0] <= legs_percentiles[1] <= 100.0:
        raise InvalidInputError(
            f"legs_percentiles must be two percentiles in [0, 100], the first not above the "
            f"second, got {legs_percentiles}",
            field="legs_percentiles",
        )
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
    stack, known = _of_the_scene(stack, motion_threshold, foreign_share)
    median, diff, moving = _median_and_motion(
        stack, motion_threshold, min_motion_frames, kernel, known
    )
    if stabilise:
        # Register every sample onto the rough median through the static scene, then redo.
        # A shift beyond drift is no drift (a scene change, or the correlation locked onto the
        # picture's own borders): such a sample is left where it is.
        static = cv2.dilate(moving, kernel, iterations=4) == 0
        bound = max_shift * max(stack.shape[1:3])
        shifts = [estimate_shift(median, frame, static) for frame in stack]
        shifts = [(dx, dy) if max(abs(dx), abs(dy)) <= bound else (0.0, 0.0) for dx, dy in shifts]
        stack = np.stack(
            [shift_image(f, dx, dy) for f, (dx, dy) in zip(stack, shifts, strict=True)]
        )
        median, diff, moving = _median_and_motion(
            stack, motion_threshold, min_motion_frames, kernel
        )
    height, width = median.shape[:2]
    # The athlete is the largest moving blob (with any blob of comparable size); small blobs
    # are compression flicker and camera jitter on high-contrast scenery.
    n_blobs, blobs, stats, _ = cv2.connectedComponentsWithStats(moving, connectivity=8)
    areas = stats[1:, cv2.CC_STAT_AREA]
    if n_blobs <= 1 or areas.max() < min_moving_share * height * width:
        return SceneEstimate(median, median, np.zeros((height, width), bool))
    keep = 1 + np.flatnonzero(areas >= blob_share * areas.max())
    moving = np.isin(blobs, keep).astype(np.uint8)

    # Only where an athlete can stand: around the moving region, down to the ground.
    ys, xs = np.nonzero(moving)
    x0, x1, y0 = xs.min(), xs.max(), ys.min()
    pad = int(stand_pad * (x1 - x0 + 1))
    region = np.zeros_like(moving)
    region[y0:, max(x0 - pad, 0) : min(x1 + pad + 1, width)] = 1

    # Where legs stand: below the middle of the moving region, within the central columns of
    # its lower half (a club or racket sweeps far wider than the legs ever stand).
    mid = int(np.median(ys))
    lower = ys >= mid
    lx0, lx1 = np.percentile(xs[lower], legs_percentiles).astype(int)
    low_pad = int(legs_pad * (lx1 - lx0 + 1))
    legs = np.zeros_like(moving)
    legs[mid:, max(lx0 - low_pad, 0) : min(lx1 + low_pad + 1, width)] = 1

    # Colour models: the athlete from moving pixels in the frames they move in; the scene from
    # the median outside the moving region.
    moving_now = (diff > motion_threshold) & moving.astype(bool)[None]
    person_pixels = stack[moving_now]
    outside = cv2.dilate(moving, kernel, iterations=2) == 0
    scene_pixels = median[outside]
    n_bins = colour_bins**3
    person_hist = np.bincount(_colour_index(person_pixels, colour_bins), minlength=n_bins) + 1.0
    scene_hist = np.bincount(_colour_index(scene_pixels, colour_bins), minlength=n_bins) + 1.0
    scene_prob = scene_hist / scene_hist.sum()
    ratio = (person_hist / person_hist.sum()) / scene_prob
    candidate = ratio[_colour_index(median, colour_bins)] > likelihood_ratio
    if rare_colour > 0:
        # Clothing that never moves never enters the athlete's colour model; it shows instead
        # as a colour the scene does not have. The scene model for this comes from outside the
        # legs' region too (motionless legs would otherwise lend it their colour), on coarse,
        # smoothed bins so that textured scenery (grass, foliage) is well covered, and the
        # search stays low, where legs stand: rare-coloured scenery (a post, a flag) is as
        # likely higher up.
        far_scene = median[outside & (legs == 0)]
        if far_scene.shape[0] >= min_scene_pixels:
            hist = np.bincount(_colour_index(far_scene, rare_bins), minlength=rare_bins**3)
            hist = hist.reshape(rare_bins, rare_bins, rare_bins).astype(np.float64)
            for axis in range(3):
                hist = hist + np.roll(hist, 1, axis) + np.roll(hist, -1, axis)
            prob = hist / hist.sum()
            rare = prob[np.unravel_index(_colour_index(median, rare_bins), prob.shape)]
            candidate |= (rare < rare_colour / rare_bins**3) & (legs > 0)
    # Above the legs, a part of the athlete that stays put (a head held still) is rarer than
    # scenery the moving arms and club uncover, which lends the athlete's colour model its
    # colours: trust the colour models only where legs stand.
    candidate &= legs > 0
    candidate = candidate.astype(np.uint8)
    candidate &= region
    candidate = cv2.morphologyEx(candidate, cv2.MORPH_CLOSE, kernel)
    _, labels = cv2.connectedComponents(candidate, connectivity=8)
    touching = np.unique(labels[(cv2.dilate(moving, kernel) > 0) & (candidate > 0)])
    static_person = np.isin(labels, touching[touching > 0])
    if not static_person.any():
        return SceneEstimate(median, median, static_person)
    fill = cv2.dilate(static_person.astype(np.uint8), kernel, iterations=2)
    fill = _fill_holes(fill)
    background = cv2.inpaint(median, fill, inpaint_radius, cv2.INPAINT_TELEA)
    return SceneEstimate(median, background, fill.astype(bool))


def plate_like(
    own: SceneEstimate,
    plate: Image,
    median: Image,
    *,
    change: float = 12.0,
    same_scene: float = 0.8,
) -> Image:
    """``own``'s plate, made consistent with another clip's of the same scene (a reference
    filmed from the same camera): that clip's ``plate`` wherever the two clips' medians show
    the same, ``own``'s elsewhere; ``own``'s plate whole when the medians agree on less than
    ``same_scene`` of the pixels (another scene, other light, another framing).

    Both clips' athletes stand still for most of them, at address, so both medians keep
    whatever of them does not move: the head and the torso, and the legs where the motion
    and colour evidence does not find them. Which of those parts are filled in depends on
    the samples, and a silhouette is cut against the plate, so two estimates of one scene can
    cut one pose two ways: the legs of one clip's key frames and not of the other's frames.
    Where the medians agree (within ``change`` grey levels in every channel, well under the
    difference a silhouette is cut at), the scene there and the athlete still in it are the
    same, and one plate serves both, filled in alike. (Two estimates of one clip's scene agree
    so on 98% of the pixels or more on the real clips of ``bench/real_clips.py``, and a clip
    and its copy slowed down on 99.8%; synthetic scenes drawn from other seeds, on under
    half.)
    Where they differ, something moved between the clips (the athlete stands elsewhere, a
    bag was put down): the clip's own median there says what its frames show.
    """
    if plate.shape != own.plate.shape or median.shape != own.median.shape:
        return own.plate
    same = channel_max(cv2.absdiff(own.median, median)) <= change
    if same.mean() < same_scene:
        return own.plate
    return np.where(same[..., None], plate, own.plate)


def temporal_median(stack: NDArray[np.uint8], chunk: int = 1 << 17) -> NDArray[np.uint8]:
    """Each pixel's median over a stack of images, as ``np.median(stack, axis=0)`` cast to
    ``uint8`` gives it (for an even count, the mean of the two middle values, rounded down).

    The middle values come out of a sorting network (Batcher's odd-even merge sort, cut down
    to the comparisons its middle outputs depend on): a fixed sequence of element-wise minima
    and maxima, which vectorise over the pixels, in place of a partial sort of every pixel's
    values. The pixels are taken ``chunk`` at a time, so that the stack's rows being compared
    stay in the processor's cache: for 24 samples of 640x360, 7 ms against about 170 ms for
    eight counts of bitwise comparisons, and 30 times faster than NumPy's own median.
    """
    if stack.dtype != np.uint8:
        fallback: NDArray[np.uint8] = np.median(stack, axis=0).astype(np.uint8)
        return fallback
    n = stack.shape[0]
    flat = stack.reshape(n, -1)
    ranks = (n // 2,) if n % 2 else (n // 2 - 1, n // 2)
    steps, outputs = _selection_network(n, ranks)
    pixels = flat.shape[1]
    middle = np.empty(pixels, np.uint8)
    width = max(min(chunk, pixels), 1)
    rows, spare = np.empty((n, width), np.uint8), np.empty(width, np.uint8)
    for start in range(0, pixels, width):
        stop = min(start + width, pixels)
        block = rows[:, : stop - start]
        block[...] = flat[:, start:stop]
        values = list(block)
        free = spare[: stop - start]
        for low, high in steps:  # the smaller value to ``low``'s row, the larger to ``high``'s
            np.minimum(values[low], values[high], out=free)
            np.maximum(values[low], values[high], out=values[high])
            values[low], free = free, values[low]
        if len(outputs) == 1:
            middle[start:stop] = values[outputs[0]]
        else:
            a, b = values[outputs[0]], values[outputs[1]]
            middle[start:stop] = (a >> 1) + (b >> 1) + (a & b & 1)  # (a + b) // 2, in uint8
    return middle.reshape(stack.shape[1:])


def _merge_sort_network(size: int) -> list[tuple[int, int]]:
    """The comparators of Batcher's odd-even merge sort of ``size`` (a power of two) wires, in
    order: each pair (i, j), i < j, puts the smaller of its two values on wire i."""
    pairs = []
    merged = 1
    while merged < size:
        step = merged
        while step >= 1:
            for j in range(step % merged, size - step, 2 * step):
                for i in range(min(step, size - j - step)):
                    if (i + j) // (2 * merged) == (i + j + step) // (2 * merged):
                        pairs.append((i + j, i + j + step))
            step //= 2
        merged *= 2
    return pairs


@functools.cache
def _selection_network(n: int, ranks: tuple[int, ...]) -> tuple[list[tuple[int, int]], list[int]]:
    """The comparisons that bring the ``ranks``-th smallest of ``n`` values (counted from 0) to
    known rows: a merge sort network of the next power of two wires, its extra wires holding
    the lowest and the highest value (half each), the comparators none of those outputs
    depends on dropped, and those with an extra wire resolved in advance (they compare
    nothing). Returns the comparisons as pairs of rows (the smaller value to the first) and
    the row of each rank."""
    size = 1 << max(n - 1, 1).bit_length()
    below = (size - n) // 2
    needed = {rank + below for rank in ranks}
    kept = []
    for pair in reversed(_merge_sort_network(size)):
        if needed.intersection(pair):
            kept.append(pair)
            needed.update(pair)
    lowest, highest = -1, -2
    wires = [lowest] * below + list(range(n)) + [highest] * (size - n - below)
    steps = []
    for i, j in reversed(kept):
        if wires[i] == lowest or wires[j] == highest:
            continue  # already in order
        if wires[i] == highest or wires[j] == lowest:
            wires[i], wires[j] = wires[j], wires[i]
            continue
        steps.append((wires[i], wires[j]))
    return steps, [wires[rank + below] for rank in ranks]


_Known = tuple[NDArray[np.uint8], NDArray[np.uint8]]


def _of_the_scene(
    stack: NDArray[np.uint8], threshold: float, share: float
) -> tuple[NDArray[np.uint8], _Known | None]:
    """The samples that show the scene: those not differing from the median almost everywhere;
    and, when they are all the samples, their median and the samples' differences from it
    (:func:`abs_diff_max`; None when some were left out)."""
    median = temporal_median(stack)
    diff = abs_diff_max(stack, median)
    foreign = (diff > threshold).mean(axis=(1, 2)) > share
    if foreign.any() and (~foreign).sum() >= max(3, foreign.sum()):
        scene: NDArray[np.uint8] = stack[~foreign]
        return scene, None
    return stack, (median, diff)


def _median_and_motion(
    stack: NDArray[np.uint8], threshold: float, min_frames: int, kernel: NDArray[np.uint8],
    known: _Known | None = None,
) -> tuple[Image, NDArray[np.uint8], NDArray[np.uint8]]:  # fmt: skip
    """The stack's median, the samples' differences from it and where it moves (the median
    and differences ``known`` already, when given)."""
    if known is None:
        median = temporal_median(stack)
        known = median, abs_diff_max(stack, median)
    median, diff = known
    moving = ((diff > threshold).sum(axis=0) >= min_frames).astype(np.uint8)
    return median, diff, cv2.morphologyEx(moving, cv2.MORPH_OPEN, kernel)


def _fill_holes(mask: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """``mask`` with every region it encloses filled (a limb seen only by its outline)."""
    padded = np.pad(mask, 1)
    flood = padded.copy()
    cv2.floodFill(flood, None, (0, 0), 1)
    holes = flood[1:-1, 1:-1] == 0
    return np.where(holes, 1, mask).astype(np.uint8)


def thumbnail(image: Image, side: int = 64) -> Image:
    """``image`` shrunk (by area) so that its longer side is ``side`` pixels: what tells one shot
    of a clip from another. Halved first while it is four times as large or more (OpenCV
    averages whole halves about twice as fast as it spreads an uneven factor), then brought to
    size: a tenth of a millisecond for a 640x360 frame."""
    while min(image.shape[:2]) >= 2 and max(image.shape[:2]) >= 4 * side:
        image = cv2.resize(
            image, (image.shape[1] // 2, image.shape[0] // 2), interpolation=cv2.INTER_AREA
        )
    height, width = image.shape[:2]
    factor = side / max(height, width)
    size = (max(round(width * factor), 1), max(round(height * factor), 1))
    small: Image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    return small


def unlike_share(image: Image, other: Image, threshold: float = 30.0) -> float:
    """Share of the pixels where ``image`` and ``other`` (of one shape) differ by more than
    ``threshold`` grey levels in some channel."""
    return float((abs_diff_max(image, other) > threshold).mean())


class CutDetector:
    """Where a clip cuts from one shot to another, found frame by frame: a frame whose thumbnail
    differs from the one before over more than ``share`` of its pixels begins a new shot.

    From one frame to the next an athlete's motion changes little of the picture (at most 0.06
    over the real clips of ``bench/real_clips.py``, their fastest downswings included), where a
    cut changes most of it (0.39 to 0.52 from a shot to the same one zoomed 1.3x, 0.8 to a
    phone's control centre, 1.0 from a black frame). Only the last frame's thumbnail is kept;
    a thumbnail made another way, a pixel wider or narrower, is brought to the first one's
    size.
    """

    def __init__(self, share: float = 0.2, threshold: float = 30.0, side: int = 64) -> None:
        self.share, self.threshold, self.side = share, threshold, side
        self.cuts: list[int] = []
        self._last: Image | None = None

    def add(self, index: int, frame: Image) -> None:
        """Take frame ``index`` of the clip (the frames in order; one or two may be missing,
        and a frame no larger than a thumbnail is taken as one)."""
        small = frame if max(frame.shape[:2]) <= self.side else thumbnail(frame, self.side)
        last, self._last = self._last, small
        if last is None:
            return
        if small.shape != last.shape:
            small = cv2.resize(small, (last.shape[1], last.shape[0]), interpolation=cv2.INTER_AREA)
            self._last = small
        if unlike_share(small, last, self.threshold) > self.share:
            self.cuts.append(index)


def shot_of(index: int, cuts: Sequence[int]) -> int:
    """The shot frame ``index`` is in, counted from 0, for a clip that cuts at ``cuts``
    (the first frame of each new shot, in order)."""
    return int(np.searchsorted(np.asarray(cuts, dtype=np.int64), index, side="right"))


def shot_groups(
    frames: Sequence[Image] | NDArray[np.uint8],
    shots: Sequence[int],
    *,
    threshold: float = 30.0,
    same_share: float = 0.15,
    still_share: float = 0.3,
    min_samples: int = 3,
    side: int = 64,
) -> list[list[int]]:
    """The background samples ``frames`` of a clip grouped by the scene they show, when the
    clip cuts between scenes that each hold enough samples for a background of their own; one
    group of all of them otherwise.

    A broadcast cuts from the swing to its replay from another camera (or the same one zoomed),
    and either may hold most of the clip: a median over both is neither's scene. ``shots``
    gives the shot of each sample (:func:`shot_of`, from a :class:`CutDetector`). Shots whose
    samples' medians differ over less than ``same_share`` of their pixels show one scene (an
    overlay shown and taken away) and are one group. A group is a scene of its own when it
    holds ``min_samples`` samples or more, and when its samples differ from their median over
    less than ``still_share`` of their pixels (their median): the samples of a camera that
    pans all through a shot share no scene. The samples of no such group are left out. With
    fewer than two such groups there is one group of all the samples, as for a clip of one
    shot (:func:`estimate_background` then leaves out a minority of samples of another scene).
    """
    if len(shots) != len(frames):
        raise InvalidInputError(
            f"one shot per sample is needed: {len(shots)} shots for {len(frames)} samples",
            field="shots",
        )
    thumbs = [thumbnail(np.asarray(frame), side) for frame in frames]
    groups: list[list[int]] = []
    medians: list[Image] = []
    for shot in dict.fromkeys(shots):  # in order of their first sample
        members = [i for i, s in enumerate(shots) if s == shot]
        median = temporal_median(np.stack([thumbs[i] for i in members]))
        same = [k for k, m in enumerate(medians) if unlike_share(median, m, threshold) < same_share]
        if not same:
            groups.append(members)
            medians.append(median)
            continue
        groups[same[0]] = sorted(groups[same[0]] + members)
        medians[same[0]] = temporal_median(np.stack([thumbs[i] for i in groups[same[0]]]))
    scenes = [
        group
        for group, median in zip(groups, medians, strict=True)
        if len(group) >= min_samples
        and float(np.median([unlike_share(thumbs[i], median, threshold) for i in group]))
        < still_share
    ]
    if len(scenes) < 2:
        return [list(range(len(thumbs)))]
    return scenes
