"""The camera checked against the table's fiducials, on frames of the simulated cell: hostile
surfaces, drifting light, flicker, glints, the arm's shadow, a coin over one mark."""

from __future__ import annotations

import math
import re
from dataclasses import replace

import numpy as np
import pytest

from sorter_gui.calibration.drift import (
    DriftSettings,
    corrected_mapping,
    fiducial_pixels,
    measure_drift,
)
from sorter_gui.domain.arm import Pose
from sorter_gui.sim.camera import SimCamera
from sorter_gui.sim.hostile import HOSTILE_DEFAULTS, make_hostile_scene
from sorter_gui.sim.marks import DEFAULT_FIDUCIALS_MM
from sorter_gui.sim.scene import SimPart
from sorter_gui.sim.world import SimWorld

CHECK = DriftSettings(DEFAULT_FIDUCIALS_MM)


def hostile_camera(seed: int, extra: tuple[SimPart, ...] = ()) -> SimCamera:
    scene = make_hostile_scene(seed, 16, HOSTILE_DEFAULTS)
    scene = replace(scene, parts=scene.parts + extra)
    world = SimWorld(scene, settings=HOSTILE_DEFAULTS, fiducials_mm=DEFAULT_FIDUCIALS_MM)
    return SimCamera(world, fps=None)


def frame(camera: SimCamera, shift=(0.0, 0.0), clock: int = 0, index: int = 0, tool=None):  # type: ignore[no-untyped-def]
    snap = camera.world.snapshot()
    snap = replace(snap, shift_px=shift, clock=clock, tool=tool or snap.tool)
    return camera.render(snap, index)


def coin_over(mark: tuple[float, float], off_mm: float) -> SimPart:
    """A coin whose edge covers about half of a fiducial."""
    return SimPart("coin", -1, mark[0] + off_mm, mark[1], 0.0, 9.0, 9.0, 1.5, 3, "coin")


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_clean_frames_are_where_calibrated(seed: int) -> None:
    camera = hostile_camera(seed)
    mapping = camera.mapping()
    mark = DEFAULT_FIDUCIALS_MM[seed % 6]
    for clock, index in ((0, 0), (5, 3), (11, 8), (17, 21)):  # the light drifts, flickers
        shadow = Pose(mark[0] - 20, mark[1] - 15, -20.0)  # the arm's shadow over one mark
        reading = measure_drift(
            frame(camera, clock=clock, index=index, tool=shadow), mapping, CHECK
        )
        assert reading.sure and len(reading.seen) == 6
        assert not reading.moved, reading.describe()
        assert reading.shift_px < 0.3


@pytest.mark.parametrize(("seed", "turn_deg"), [(4, 0.0), (5, 100.0), (6, 225.0), (7, 300.0)])
def test_a_2px_bump_is_noticed_and_measured(seed: int, turn_deg: float) -> None:
    camera = hostile_camera(seed)
    a = math.radians(turn_deg)
    shift = (2.0 * math.cos(a), 2.0 * math.sin(a))
    reading = measure_drift(frame(camera, shift, clock=seed), camera.mapping(), CHECK)
    assert reading.moved
    assert math.dist(reading.offset_px, shift) < 0.2
    assert reading.shift_mm == pytest.approx(2.0 / camera.geometry.scale_px_per_mm, abs=0.05)
    assert re.fullmatch(
        r"camera moved 2\.[01] px \(0\.3 mm\) since calibration \(6 of 6 fiducials\)",
        reading.describe(),
    )


def test_the_corrected_mapping_sees_the_bumped_camera_as_calibrated() -> None:
    camera = hostile_camera(8)
    mapping = camera.mapping()
    bumped = frame(camera, (-3.0, 2.5), clock=4)
    reading = measure_drift(bumped, mapping, CHECK)
    fixed = corrected_mapping(mapping, reading)
    again = measure_drift(bumped, fixed, CHECK)
    assert again.sure and not again.moved and again.shift_px < 0.2
    # a mark seen in the bumped frame maps to its table position within a few hundredths
    seen = fiducial_pixels(mapping, DEFAULT_FIDUCIALS_MM) + np.array([-3.0, 2.5])
    err = np.linalg.norm(fixed.pixel_to_table(seen) - np.array(DEFAULT_FIDUCIALS_MM), axis=1)
    assert err.max() < 0.05
    assert np.linalg.norm(mapping.pixel_to_table(seen) - DEFAULT_FIDUCIALS_MM, axis=1).min() > 0.4


@pytest.mark.parametrize("off_mm", [4.0, 6.0, 8.0])
def test_a_partly_covered_fiducial_does_not_mislead(off_mm: float) -> None:
    covered = DEFAULT_FIDUCIALS_MM[1]
    camera = hostile_camera(9, (coin_over(covered, off_mm),))
    mapping = camera.mapping()
    clean = measure_drift(frame(camera, clock=2), mapping, CHECK)
    assert clean.sure and not clean.moved, clean.describe()
    bumped = measure_drift(frame(camera, (0.0, -2.0), clock=2), mapping, CHECK)
    assert bumped.moved and len(bumped.seen) >= 5
    assert math.dist(bumped.offset_px, (0.0, -2.0)) < 0.2


def test_too_few_marks_seen_says_so_and_never_trips() -> None:
    marks = DEFAULT_FIDUCIALS_MM
    coins = tuple(replace(coin_over(m, 0.0), id=f"c{i}") for i, m in enumerate(marks[1:]))
    camera = hostile_camera(10, coins)
    reading = measure_drift(frame(camera, (2.0, 2.0)), camera.mapping(), CHECK)
    assert not reading.sure and not reading.moved
    assert reading.seen == ()
    assert "not checked: 0 of 6 fiducials" in reading.describe()
    with pytest.raises(ValueError, match="too few fiducials"):
        corrected_mapping(camera.mapping(), reading)


@pytest.mark.parametrize("shift", [(60.0, 0.0), (0.0, -45.0), (20.0, 20.0), (-18.0, 24.0)])
def test_a_big_bump_is_found_beyond_the_first_search(shift) -> None:  # type: ignore[no-untyped-def]
    camera = hostile_camera(11)
    reading = measure_drift(frame(camera, shift), camera.mapping(), CHECK)
    assert reading.moved  # at least the two marks on the far side stay in view
    assert math.dist(reading.offset_px, shift) < 0.3


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("tolerance_px", 0.0, "tolerance_px must be a number > 0"),
        ("radius_mm", float("nan"), "radius_mm must be a number > 0"),
        ("min_marks", 0, "min_marks must be at least 1"),
        ("fiducials_mm", ((1.0, float("inf")),), "fiducials_mm must be finite"),
    ],
)
def test_bad_settings_say_which(key: str, value: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        replace(CHECK, **{key: value})
