"""Augmentations: the label maps are checked by transforming a drawn part and measuring it."""

from __future__ import annotations

import numpy as np
import pytest
from vision_helpers import draw_part, measured_angle

from sorter_gui.vision.augment import (
    Augmenter,
    hflip,
    photometric,
    rot90,
    scale_crop,
    transpose,
    vflip,
)
from sorter_gui.vision.dataset import Sample
from sorter_gui.vision.detection import direction_of_angle


def part_sample(angle: float, size: tuple[int, int] = (200, 160)) -> Sample:
    w, h = size
    image = np.zeros((h, w, 3), dtype=np.uint8)
    x, y, bw, bh = draw_part(image, (70.0, 60.0), 90.0, 14.0, angle, (255, 255, 255))
    return Sample.from_labels(
        7, image, [[x, y, x + bw, y + bh]], [2], [direction_of_angle(angle)], [angle % 180]
    )


def blob_box(image: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(image[..., 0] > 60)
    return np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], dtype=np.float64)


def angle_error(a: float, b: float) -> float:
    d = abs(a - b) % 180.0
    return min(d, 180.0 - d)


@pytest.mark.parametrize("angle", [2.0, 44.0, 47.0, 88.0, 133.0, 139.0])
@pytest.mark.parametrize(
    ("transform", "direction_map"),
    [
        (hflip, [0, 3, 2, 1]),
        (vflip, [0, 3, 2, 1]),
        (lambda s: rot90(s, 1), [2, 3, 0, 1]),
        (lambda s: rot90(s, 2), [0, 1, 2, 3]),
        (lambda s: rot90(s, 3), [2, 3, 0, 1]),
        (transpose, [2, 1, 0, 3]),
        (lambda s: scale_crop(s, 1.3, (0.0, 0.0)), [0, 1, 2, 3]),
        (lambda s: scale_crop(s, 0.7, (0.3, 0.8)), [0, 1, 2, 3]),
    ],
)
def test_labels_follow_the_pixels(transform, direction_map, angle: float) -> None:
    before = part_sample(angle)
    after = transform(before)
    seen = measured_angle(after.image)
    assert angle_error(seen, float(after.angles[0])) < 2.0
    assert after.directions[0] == direction_of_angle(seen)
    assert after.directions[0] == direction_map[before.directions[0]]
    assert after.categories.tolist() == [2]
    assert np.allclose(after.boxes_xyxy[0], blob_box(after.image), atol=3.5)


def test_rot90_swaps_the_size_and_four_turns_are_identity() -> None:
    s = part_sample(30.0)
    turned = rot90(s, 1)
    assert turned.image.shape == (200, 160, 3)
    back = rot90(turned, 3)
    assert np.array_equal(back.image, s.image)
    assert np.allclose(back.boxes_xyxy, s.boxes_xyxy, atol=1e-4)
    assert np.allclose(back.angles, s.angles, atol=1e-4)


def test_scale_crop_drops_parts_that_leave_the_view() -> None:
    s = part_sample(0.0)  # part near the top-left corner
    cropped = scale_crop(s, 2.0, (1.0, 1.0))  # keep the bottom-right quarter
    assert len(cropped) == 0 and cropped.image.shape == s.image.shape


def test_photometric_changes_pixels_only() -> None:
    s = part_sample(100.0)
    out = photometric(s, np.random.default_rng(3))
    assert out.image.shape == s.image.shape and out.image.dtype == np.uint8
    assert not np.array_equal(out.image, s.image)
    assert np.array_equal(out.boxes_xyxy, s.boxes_xyxy)
    assert np.array_equal(out.directions, s.directions)


def test_augmenter_is_seeded_and_consistent() -> None:
    aug = Augmenter(allow_resize=True, photometric_probability=0.0)
    for seed in range(12):
        s = part_sample(47.0, size=(200, 200))
        a = aug(s, np.random.default_rng(seed))
        b = aug(s, np.random.default_rng(seed))
        assert np.array_equal(a.image, b.image)
        if len(a):
            seen = measured_angle(a.image)
            assert a.directions[0] == direction_of_angle(seen)
    img, boxes, _, _, angles = aug.apply_arrays(
        s.image, s.boxes_xyxy, s.categories, s.directions, None, np.random.default_rng(0)
    )
    assert img.dtype == np.uint8 and boxes.shape[1] == 4 and np.isnan(angles).all()
