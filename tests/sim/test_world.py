"""Seeded scenes and the shared table."""

from __future__ import annotations

import math

import pytest

from sorter_gui.domain.arm import ArmLimits, Pose
from sorter_gui.sim import SimCamera, SimWorld, make_scene
from sorter_gui.sim.scene import rectangles_overlap
from sorter_gui.vision.detection import CATEGORIES


def test_same_seed_same_table() -> None:
    assert make_scene(4, 15) == make_scene(4, 15)
    assert make_scene(4, 15) != make_scene(5, 15)
    assert len(make_scene(4, 15).parts) == 15


def test_scene_parts_are_pickable_apart_and_in_reach() -> None:
    limits = ArmLimits()
    scene = make_scene(11, 30)
    for i, a in enumerate(scene.parts):
        assert limits.violation(Pose(a.x_mm, a.y_mm, -50.0)) is None
        for b in scene.parts[i + 1 :]:
            assert not rectangles_overlap(a, b, 3.9), (a.id, b.id)


@pytest.mark.parametrize(("width", "height"), [(640, 512), (1280, 1024), (2448, 2050)])
def test_every_part_is_in_view_at_each_resolution(width: int, height: int) -> None:
    world = SimWorld(make_scene(2, 20))
    cam = SimCamera(world, width, height, noise_sigma=0)
    labels = cam.annotations()
    assert len(labels) == 20
    for lab in labels:
        x, y, w, h = lab.bbox_xywh
        assert x > 0 and y > 0 and x + w < width and y + h < height


def test_the_whole_view_is_within_reach() -> None:
    limits = ArmLimits()
    for w, h in ((640, 512), (1280, 1024), (2448, 2050)):
        corners = SimWorld().mount.geometry(w, h).view_polygon_mm()
        for x, y in corners:
            assert limits.min_radius_mm < math.hypot(x, y) < limits.max_radius_mm


def test_bins_one_per_category_reachable_and_outside_the_view() -> None:
    world = SimWorld()
    assert set(world.bins) == set(CATEGORIES)
    geometry = world.mount.geometry()
    for x, y, z in world.bins.values():
        assert ArmLimits().violation(Pose(x, y, z)) is None
        u, v = geometry.table_to_pixel([x, y])[0]
        assert not (0 <= u < geometry.width and 0 <= v < geometry.height)


def test_default_table_height_matches_the_config() -> None:
    from sorter_gui.config import ArmConfig

    assert SimWorld().table_z_mm == ArmConfig().table_z_mm


def test_too_many_parts_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="fewer parts"):
        make_scene(0, 60, margin_mm=60.0)


def test_unreachable_bin_is_refused() -> None:
    with pytest.raises(ValueError, match="unreachable"):
        SimWorld(bins={"stabilivolt": (400.0, 0.0, -20.0)})
