"""The hostile table: heaps physically stacked, strangers never catalogue parts, jaws that take
room, light that drifts over a job, a camera bumped by the configured pixels."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sorter_gui.config import ArmConfig, SimConfig
from sorter_gui.domain.arm import Pose
from sorter_gui.sim import SimCamera, SimWorld
from sorter_gui.sim.hostile import (
    HOSTILE_DEFAULTS,
    HostileSettings,
    TableLook,
    _camera_axes,
    make_hostile_scene,
    settings_from_config,
)
from sorter_gui.sim.jaws import Jaws
from sorter_gui.sim.scene import SimPart, SimScene, rectangles_overlap
from sorter_gui.sim.stranger_looks import STRANGER_KINDS

Z = -50.0


def part(pid: str, x: float, y: float, angle: float = 0.0, category: int = 0, **kw) -> SimPart:
    size = {"length_mm": 8.0, "width_mm": 2.0, "height_mm": 2.0} | kw
    return SimPart(pid, category, x, y, angle, **size)


def grasp(world: SimWorld, p: SimPart, r: float | None = None):
    world.set_tool_pose(Pose(p.x_mm, p.y_mm, Z, p.angle_deg if r is None else r))
    result = world.close_gripper(1.5, 10.0)
    world.open_gripper()  # over the table: a held part falls back where it was
    return result


def pick_into_bin(world: SimWorld, p: SimPart):
    world.set_tool_pose(Pose(p.x_mm, p.y_mm, Z, p.angle_deg))
    result = world.close_gripper(1.5, 10.0)
    if result.part is not None:
        bx, by, _ = world.bin_for_category(result.part.category_name)
        world.set_tool_pose(Pose(bx, by, -20.0, 0.0))
    world.open_gripper()
    return result


def test_the_same_seed_gives_the_same_hostile_table_with_heaps_and_strangers() -> None:
    a, b = make_hostile_scene(3, 24), make_hostile_scene(3, 24)
    assert a == b and a != make_hostile_scene(4, 24)
    strangers = [p for p in a.parts if p.id.startswith("s")]
    assert len(a.parts) == 24 + HOSTILE_DEFAULTS.strangers == 27
    assert len(strangers) == 3 and all(p.category_name not in a.names for p in strangers)
    assert len(a.on) == HOSTILE_DEFAULTS.heaps
    by_id = {p.id: p for p in a.parts}
    for upper, lower in a.on:  # a heap: the upper part lies partly on the lower one
        assert rectangles_overlap(by_id[upper], by_id[lower])


def test_touching_parts_are_closer_than_the_apart_table_allows() -> None:
    scene = make_hostile_scene(5, 24, replace(HOSTILE_DEFAULTS, heaps=0, strangers=0))
    close = sum(
        rectangles_overlap(a, b, 2.0)
        for i, a in enumerate(scene.parts)
        for b in scene.parts[i + 1 :]
    )
    assert close >= 6


def test_camera_axes_invert_the_mount() -> None:
    world = SimWorld()
    x, y = world.mount.table_from_camera_axes([[12.0, -30.0]])[0]
    assert _camera_axes(world.mount, x, y) == pytest.approx((12.0, -30.0))


def test_a_covered_part_cannot_be_lifted_until_the_upper_one_is_gone() -> None:
    lower = part("low", 220.0, 0.0, 0.0)
    upper = part("up", 223.0, 0.0, 90.0)  # across the lower one's end
    world = SimWorld(SimScene(0, (lower, upper), on=(("up", "low"),)))
    assert world.covered_by("low") == "up"
    # the jaws at the lower part's centre, outside the upper one: refused, nothing moves
    failed = grasp(world, lower)
    assert failed.part is None and "covered by up" in failed.reason
    assert world.part("low") == lower
    assert world.sim_truth()["grasps"]["on_covered"] == 1
    # the upper one lies higher: it is picked at its own height
    world.set_tool_pose(Pose(upper.x_mm, upper.y_mm, Z + lower.height_mm, 90.0))
    assert world.close_gripper(1.5, 10.0).part == upper
    world.open_gripper()  # falls back beside, no longer on the lower part
    world.remove_part("up")
    assert world.covered_by("low") is None
    assert grasp(world, lower).part == lower


def test_the_upper_part_of_a_heap_is_drawn_over_the_lower_one() -> None:
    lower = part("low", 220.0, 0.0, 0.0, category=2)
    upper = part("up", 222.0, 0.0, 90.0, category=0)
    world = SimWorld(SimScene(0, (upper, lower), on=(("up", "low"),)))
    assert [p.id for p in world.snapshot().parts] == ["low", "up"]


def test_strangers_never_count_as_catalogue_parts_and_a_picked_one_is_recorded() -> None:
    screw = SimPart("s0", -1, 200.0, 30.0, 0.0, 10.0, 5.0, 2.5, 1, "screw")
    resistor = part("s1", 240.0, 30.0, category=3, length_mm=14.0, width_mm=2.5)  # not listed
    good = part("p0", 220.0, -20.0)
    world = SimWorld(SimScene(0, (screw, resistor, good)))
    assert world.is_stranger(screw) and world.is_stranger(resistor) and not world.is_stranger(good)
    truth = world.sim_truth()
    assert truth["catalogue_parts"] == 1
    assert {e["id"]: e["reason"] for e in truth["left"]} == {
        "s0": "stranger",
        "s1": "stranger",
        "p0": "unpicked",
    }
    world.set_tool_pose(Pose(screw.x_mm, screw.y_mm, Z, 0.0))
    assert world.close_gripper(1.5, 10.0).part == screw
    assert any("s0" in e and "stranger" in e for e in world.events)
    bx, by, _ = world.bin_for_category("drcode")
    world.set_tool_pose(Pose(bx, by, -20.0, 0.0))
    world.open_gripper()
    truth = world.sim_truth()
    assert truth["strangers_binned"] == 1 and truth["grasps"]["strangers_picked"] == 1
    assert truth["catalogue_parts"] == 1 and truth["sorted"] == 0
    assert truth["bins"]["drcode"] == {"screw": 1}


def test_every_stranger_kind_is_drawn_and_never_labelled() -> None:
    parts = tuple(
        SimPart(f"s{i}", -1, 180.0 + 15 * i, 0.0, 30.0, 9.0, 6.0, 2.0, i, kind)
        for i, kind in enumerate(STRANGER_KINDS)
    )
    world = SimWorld(SimScene(0, parts))
    camera = SimCamera(world, 640, 512, fps=None, noise_sigma=0)
    empty = SimCamera(SimWorld(SimScene(0, ())), 640, 512, fps=None, noise_sigma=0)
    drawn = camera.render().astype(int) - empty.render().astype(int)
    geometry = camera.geometry
    for p in parts:
        u, v = geometry.table_to_ideal_pixel(p.center)[0]
        patch = np.abs(drawn[int(v) - 8 : int(v) + 9, int(u) - 8 : int(u) + 9])
        assert patch.max() > 30, p.kind
    assert camera.annotations() == []


def test_jaws_push_a_touching_neighbour_and_land_on_a_close_one() -> None:
    target = part("t", 220.0, 0.0, 0.0)  # along x: the jaws stand at y = +-5.5..8 mm
    beside = part("n", 220.0, 7.5, 0.0)  # its inner edge (6.5 mm out) under one jaw
    jaws = Jaws(7.0, 2.5, 11.0)
    world = SimWorld(SimScene(0, (target, beside)), jaws=jaws)
    result = grasp(world, target)
    assert result.part == target
    moved = world.part("n")
    assert moved.y_mm > beside.y_mm and moved.y_mm - moved.width_mm / 2 >= 8.0
    assert [pid for pid, _what in world.disturbed] == ["n"]
    assert result.disturbed and result.disturbed[0].id == "n"
    # a neighbour between the jaws (touching the target's side) blocks the grasp
    close = part("c", 220.0, 2.2, 0.0)
    world = SimWorld(SimScene(0, (target, close)), jaws=jaws)
    blocked = grasp(world, target)
    assert blocked.part is None and "a jaw landed on c" in blocked.reason
    assert world.sim_truth()["left"][0]["reason"] in {"blocked", "unpicked"}
    assert [pid for pid, _what in world.disturbed] == ["c"]


def test_without_jaws_and_apart_nothing_is_pushed() -> None:
    target = part("t", 220.0, 0.0, 0.0)
    beside = part("n", 220.0, 7.5, 0.0)
    world = SimWorld(SimScene(0, (target, beside)))
    assert grasp(world, target).part == target
    assert world.part("n") == beside and world.disturbed == ()


def test_a_part_with_touching_neighbours_on_both_sides_is_blocked_in_the_truth() -> None:
    target = part("t", 220.0, 0.0, 0.0)
    sides = (part("a", 220.0, 2.3, 0.0), part("b", 220.0, -2.3, 0.0))
    world = SimWorld(SimScene(0, (target, *sides)), jaws=Jaws())
    assert {e["id"]: e["reason"] for e in world.sim_truth()["left"]}["t"] == "blocked"


def _mean_frame(camera: SimCamera, world: SimWorld) -> np.ndarray:
    return camera.render(world.snapshot(), 0).reshape(-1, 3).mean(axis=0)


def test_the_light_drifts_over_a_job() -> None:
    look = TableLook(light_drift=0.2, colour_drift=0.15, drift_picks=8.0)
    parts = tuple(part(f"p{i}", 190.0 + 12 * i, 20.0) for i in range(6))
    world = SimWorld(SimScene(0, parts, look=look))
    camera = SimCamera(world, 320, 256, fps=None, noise_sigma=0)
    before = _mean_frame(camera, world)
    for p in parts[:2]:  # two picks: a quarter of the drift's period
        pick_into_bin(world, p)
    after = _mean_frame(camera, world)
    assert np.abs(after - before).max() > 5.0
    # the colour temperature moves too: blue and red do not change alike
    ratio = after / before
    assert abs(ratio[0] - ratio[2]) > 0.02


def test_flicker_changes_frames_and_a_plain_table_does_not() -> None:
    world = SimWorld(SimScene(0, (part("p", 220.0, 0.0),), look=TableLook(flicker=0.05)))
    camera = SimCamera(world, 320, 256, fps=None, noise_sigma=0)
    means = {round(float(camera.render(frame_index=i).mean()), 1) for i in range(5)}
    assert len(means) > 1
    plain = SimCamera(
        SimWorld(SimScene(0, (part("p", 220.0, 0.0),))), 320, 256, fps=None, noise_sigma=0
    )
    assert plain.renderer().effects is None
    assert len({float(plain.render(frame_index=i).mean()) for i in range(5)}) == 1


@pytest.mark.parametrize("shift", [(3.0, 0.0), (-2.0, 4.0)])
def test_the_bump_shifts_the_image_by_the_configured_pixels(shift) -> None:
    parts = tuple(part(f"p{i}", 190.0 + 12 * i, 20.0) for i in range(4))
    look = TableLook(bump_px=shift, bump_at_pick=2)
    world = SimWorld(SimScene(0, parts, look=look))
    camera = SimCamera(world, 320, 256, fps=None, noise_sigma=0)
    before = camera.render().astype(np.float32)
    pick_into_bin(world, parts[0])
    assert world.camera_shift_px() == (0.0, 0.0)
    pick_into_bin(world, parts[1])
    assert world.camera_shift_px() == shift
    world.load_state(world.to_state())  # the same table, so only the bump differs
    now = camera.render().astype(np.float32)
    expected_world = SimWorld(SimScene(0, parts[2:]))
    expected = SimCamera(expected_world, 320, 256, fps=None, noise_sigma=0).render()
    dx, dy = (int(v) for v in shift)
    h, w = before.shape[:2]
    crop = (slice(8, h - 8), slice(8, w - 8))
    moved = np.roll(expected.astype(np.float32), (dy, dx), axis=(0, 1))
    assert np.abs(now[crop] - moved[crop]).mean() < 1.0
    assert np.abs(now[crop] - expected.astype(np.float32)[crop]).mean() > 1.0


def test_settings_follow_the_table_and_each_key_overrides() -> None:
    assert SimConfig().table == "hostile"  # the simulated cell's default (issue 20)
    assert settings_from_config(SimConfig()) == HOSTILE_DEFAULTS
    assert settings_from_config(SimConfig(table="apart")) == HostileSettings()
    mixed = settings_from_config(SimConfig(strangers=0, fingers=False))
    assert mixed.strangers == 0 and not mixed.fingers and mixed.heaps == HOSTILE_DEFAULTS.heaps
    kind = settings_from_config(SimConfig(table="apart", heaps=2))
    assert kind.heaps == 2 and kind.strangers == 0 and not kind.fingers
    arm = ArmConfig()
    assert (arm.jaw_width_mm, arm.jaw_thickness_mm, arm.jaw_opening_mm) == (7.0, 2.5, 11.0)


def test_a_hostile_reset_stays_hostile() -> None:
    world = SimWorld(settings=HOSTILE_DEFAULTS)
    scene = world.reset(7, 12)
    assert len(scene.parts) == 15 and scene.look is not None and not scene.look.plain
    assert math.isfinite(scene.look.drift_picks)


def test_hostile_synthetic_images_draw_strangers_unlabelled_and_apart_stays_as_it_was() -> None:
    from sorter_gui.sim.synth import synth_sample

    plain, plain_labels = synth_sample(11, 320, 256)
    again, again_labels = synth_sample(11, 320, 256, table="apart")
    assert np.array_equal(plain, again) and plain_labels == again_labels
    image, labels = synth_sample(11, 320, 256, table="hostile", strangers=4, parts=3)
    assert not np.array_equal(image, plain)
    assert len(labels) <= 3 and all(lab.category in range(3) for lab in labels)
    printed, _ = synth_sample(2, 320, 256, table="hostile", background="printed")
    assert printed.shape == (256, 320, 3)
    with pytest.raises(ValueError, match="background 'printed'"):
        synth_sample(2, 320, 256, background="printed")


def test_a_grasp_far_from_every_part_is_counted_astray() -> None:
    p = part("p", 220.0, 0.0)
    world = SimWorld(SimScene(0, (p,)))
    world.set_tool_pose(Pose(220.0, 2.0, Z, 0.0))  # within reach of the part, off its centre
    world.close_gripper(1.5, 10.0)
    world.open_gripper()
    assert world.sim_truth()["grasps"]["astray"] == 0
    world.set_tool_pose(Pose(224.0, 0.0, Z, 0.0))
    world.close_gripper(1.5, 10.0)
    assert world.sim_truth()["grasps"]["astray"] == 1
