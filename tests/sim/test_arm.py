"""SimArm: grasp tolerance, limits before motion, e-stop, a whole sorting pass."""

from __future__ import annotations

import itertools
import threading

import pytest
from support import VirtualClock, running_in, wait_until

import sorter_gui.sim.arm
from sorter_gui.domain.angles import gripper_r_for_part
from sorter_gui.domain.arm import (
    ArmAlarm,
    ArmError,
    ArmIdentityError,
    ArmLimitError,
    ArmLinkError,
    ArmStopped,
    GripperState,
    MoveMode,
    PickParams,
    Pose,
)
from sorter_gui.sim import SimArm, SimCamera, SimPart, SimWorld, make_scene
from sorter_gui.sim.arm import SIM_SERIAL
from sorter_gui.vision.detection import CATEGORIES

FAST = 0.005


def _one_part_world(angle: float = 30.0, offset_deg: float = 0.0) -> tuple[SimWorld, SimPart]:
    part = SimPart("p0", 2, 220.0, 10.0, angle, 14.0, 3.0, 3.0, style_seed=1)
    world = SimWorld(gripper_offset_deg=offset_deg)
    world.add_part(part)
    return world, part


def _arm(world: SimWorld, **kw) -> SimArm:
    arm = SimArm(world, time_scale=kw.pop("time_scale", FAST), **kw)
    arm.connect()
    return arm


def _grip(arm: SimArm, x: float, y: float, r: float, z: float = -50.0) -> None:
    r = arm.limits.fit_rotation(Pose(x, y, z, r)).r  # the jaws are symmetric: r or r ± 180
    arm.move_to(Pose(x, y, -20.0, r), MoveMode.JUMP)
    arm.set_gripper(GripperState.OPEN)
    arm.move_to(Pose(x, y, z, r), MoveMode.MOVL)
    arm.set_gripper(GripperState.CLOSED)


@pytest.mark.parametrize("offset", [0.0, 90.0])
def test_right_angle_and_place_picks(offset: float) -> None:
    world, part = _one_part_world(30.0, offset)
    arm = _arm(world)
    _grip(arm, part.x_mm + 1.5, part.y_mm - 1.0, gripper_r_for_part(part.angle_deg + 190, offset))
    assert world.held == part and world.parts == ()


def test_wrong_angle_misses_and_leaves_the_part() -> None:
    world, part = _one_part_world(30.0)
    arm = _arm(world, angle_tolerance_deg=15.0)
    _grip(arm, part.x_mm, part.y_mm, gripper_r_for_part(part.angle_deg + 40.0))
    assert world.held is None and len(world.parts) == 1
    left = world.parts[0]
    assert left.id == part.id and abs(left.x_mm - part.x_mm) < 2.5  # at most nudged
    assert "deg off" in arm.last_grasp.reason and world.misses == 1


def test_wrong_place_misses() -> None:
    world, part = _one_part_world(0.0)
    arm = _arm(world, position_tolerance_mm=3.0)
    _grip(arm, part.x_mm + 5.0, part.y_mm, gripper_r_for_part(part.angle_deg))
    assert world.held is None and len(world.parts) == 1
    assert "mm from its centre" in arm.last_grasp.reason


def test_closing_above_the_table_misses() -> None:
    world, part = _one_part_world(0.0)
    arm = _arm(world)
    _grip(arm, part.x_mm, part.y_mm, gripper_r_for_part(part.angle_deg), z=-30.0)
    assert world.held is None and world.parts == (part,)  # not even touched


def test_limits_are_refused_before_any_motion() -> None:
    world, _ = _one_part_world()
    arm = _arm(world)
    start = arm.pose()
    version = world.version
    for bad in (
        Pose(100.0, 0.0, 0.0),  # inside min radius
        Pose(330.0, 0.0, 0.0),  # beyond max radius
        Pose(220.0, 0.0, -90.0),  # below min z
        Pose(220.0, 0.0, 0.0, 170.0),  # j4 out of range
        Pose(float("nan"), 0.0, 0.0),
    ):
        with pytest.raises(ArmLimitError):
            arm.move_to(bad)
        assert arm.pose() == start and world.version == version and arm.moves == 0
    # a pick whose drop is out of reach never starts either
    with pytest.raises(ArmLimitError):
        arm.pick_and_place(Pose(220.0, 10.0, -50.0, 0.0), Pose(400.0, 0.0, -20.0))
    assert arm.pose() == start and arm.moves == 0
    # out of the camera's way: a target beyond reach never starts, one in reach is reached
    # with its rotation fitted to the wrist
    with pytest.raises(ArmLimitError):
        arm.move_clear(Pose(400.0, 0.0, -20.0))
    assert arm.pose() == start and arm.moves == 0
    arm.move_clear(Pose(180.0, 180.0, -20.0, 170.0))
    here = arm.pose()
    assert (here.x, here.y, here.z) == (180.0, 180.0, -20.0) and abs(here.r - -10.0) < 1e-9


def test_jump_travel_takes_the_configured_time(monkeypatch: pytest.MonkeyPatch) -> None:
    world, _ = _one_part_world()
    seen: list[Pose] = []
    arm = _arm(world, time_scale=0.05, speed_mm_s=200.0, jump_height_mm=20.0, on_pose=seen.append)
    a, b = arm.pose(), Pose(250.0, 60.0, -20.0, 10.0)
    expected = arm.motion_time(a, b)
    assert expected > 0.05
    # the arm's own clock, advanced only by the move's waits: the time the move took is the
    # simulation's, exact however slow the machine
    clock = VirtualClock()
    clock.install(monkeypatch, sorter_gui.sim.arm)
    arm._estop = clock.event()  # type: ignore[assignment]
    t0 = clock.now
    arm.move_to(b)
    assert clock.now - t0 == pytest.approx(expected)
    assert arm.pose() == b
    assert len({(p.x, p.y, p.z) for p in seen}) > 2  # the tool went there step by step


def test_emergency_stop_interrupts_a_move_promptly() -> None:
    world, _ = _one_part_world()
    # each pose the move sets, and whether the e-stop was in by then
    steps: list[bool] = []
    arm = _arm(
        world, time_scale=1.0, speed_mm_s=50.0, on_pose=lambda _: steps.append(arm._estop.is_set())
    )
    target = Pose(250.0, 100.0, -20.0, 0.0)
    duration = arm.motion_time(arm.pose(), target)
    assert duration > 3.0
    errors: list[BaseException] = []
    done = threading.Event()

    def move() -> None:
        try:
            arm.move_to(target)
        except BaseException as exc:
            errors.append(exc)
        done.set()

    t = threading.Thread(target=move)
    t.start()
    # wait until the arm is visibly on its way (it starts by lifting)
    wait_until(lambda: arm.pose().z > 30.0, duration, "the arm to lift")
    arm.emergency_stop()
    assert done.wait(duration + 10.0), "the move never ended"  # a hang guard only
    t.join(10.0)
    assert isinstance(errors[0], ArmStopped)
    assert arm.pose() != target  # stopped part-way
    # promptly: the motion ended at its next step (at most the step under way when the e-stop
    # came set a pose after it), not at the end of a segment or of the move
    assert steps.count(True) <= 1 and len(steps) > steps.count(True)
    arm.time_scale = FAST
    arm.move_to(Pose(220.0, 0.0, 0.0, 0.0), MoveMode.MOVL)  # and it moves again afterwards
    assert arm.pose() == Pose(220.0, 0.0, 0.0, 0.0)


def test_emergency_stop_interrupts_a_dwell() -> None:
    world, _ = _one_part_world()
    arm = _arm(world, time_scale=1.0)
    errors: list[BaseException] = []

    def dwell() -> None:
        try:
            arm.dwell(5.0)
        except BaseException as exc:
            errors.append(exc)

    t = threading.Thread(target=dwell)
    t.start()
    wait_until(lambda: running_in(t, SimArm._wait), 5.0, "the dwell to start waiting")
    arm.emergency_stop()
    t.join(5.0 + 10.0)  # a hang guard only: a dwell the e-stop missed ends by itself
    assert not t.is_alive()
    # cut short: a dwell that ran its 5 s out would have returned without an error
    assert len(errors) == 1 and isinstance(errors[0], ArmStopped)


def test_an_emergency_stop_between_two_steps_of_a_pick_stops_the_cycle() -> None:
    world, part = _one_part_world()
    arm = _arm(world)
    opened = arm.set_gripper

    def open_then_estop(state: GripperState) -> None:
        opened(state)
        if state == GripperState.OPEN:
            arm.emergency_stop()  # lands after the step, before the descent starts

    arm.set_gripper = open_then_estop  # type: ignore[method-assign]
    pick = Pose(part.x_mm, part.y_mm, 0.0, gripper_r_for_part(part.angle_deg))
    with pytest.raises(ArmStopped, match="pick cycle"):
        arm.pick_and_place(pick, Pose(*world.bins["inductance"]), PickParams())
    assert arm.pose().z == pytest.approx(PickParams().approach_z_mm)  # never descended
    assert part in world.parts
    arm.move_to(Pose(200, 0, 0, 0))  # the next command after the e-stop runs normally


def test_alarms_block_motion_until_cleared_and_disconnected_refuses() -> None:
    world, _ = _one_part_world()
    arm = _arm(world)
    arm.raise_alarm(7)
    assert arm.alarms() == (7,)
    with pytest.raises(ArmAlarm):
        arm.move_to(Pose(220.0, 0.0, 0.0))
    arm.clear_alarms()
    arm.move_to(Pose(220.0, 0.0, 0.0))
    arm.close()
    with pytest.raises(ArmError, match="not connected"):
        arm.move_to(Pose(220.0, 0.0, 0.0))


def test_release_over_a_bin_counts_it_elsewhere_drops_it() -> None:
    world, part = _one_part_world(0.0)
    arm = _arm(world)
    _grip(arm, part.x_mm, part.y_mm, gripper_r_for_part(part.angle_deg))
    arm.move_to(Pose(230.0, -20.0, -20.0, 0.0))
    arm.set_gripper(GripperState.OPEN)
    assert world.parts[0].center == pytest.approx((230.0, -20.0))
    _grip(arm, 230.0, -20.0, gripper_r_for_part(world.parts[0].angle_deg))
    bx, by, bz = world.bins["inductance"]
    arm.move_to(Pose(bx, by, bz, 0.0))
    arm.set_gripper(GripperState.OPEN)
    assert world.parts == () and world.bin_counts["inductance"] == 1


def _sorting_pass(world: SimWorld, image_angle) -> dict[str, int]:
    """Ground-truth boxes → the camera's mapping → Arm.pick_and_place, the gripper turned to
    ``image_angle(label)``; returns the parts attempted per category."""
    camera = SimCamera(world, 1280, 1024, fps=None)
    arm = _arm(world)
    mapping = camera.mapping()
    counts = {name: 0 for name in CATEGORIES}
    for lab in camera.annotations():
        x, y, w, h = lab.bbox_xywh
        u, v = x + w / 2 - 0.5, y + h / 2 - 0.5
        px, py = mapping.pixel_to_table([[u, v]])[0]
        r = mapping.gripper_angle(u, v, image_angle(lab))
        drop = world.bins[CATEGORIES[lab.category]]
        arm.pick_and_place(Pose(px, py, -50.0, r), Pose(*drop, 0.0), PickParams(dwell_s=0.3))
        counts[CATEGORIES[lab.category]] += 1
    return counts


@pytest.mark.parametrize("seed", [0, 1])
def test_a_sorting_pass_at_the_parts_own_angle_empties_an_any_angle_table(seed: int) -> None:
    world = SimWorld(make_scene(seed, 12))
    counts = _sorting_pass(world, lambda lab: lab.angle_deg)
    assert world.parts == ()
    assert world.bin_counts == counts and world.misses == 0
    for name, parts in world.bin_contents.items():
        assert all(p.category_name == name for p in parts)


def test_the_direction_class_angle_misses_parts_at_any_angle_but_not_in_paper_mode() -> None:
    """What a four-class detector reports (the class's nominal angle) is up to 22.5° off a
    part lying at any angle; the gripper holds only within 15°."""
    world = SimWorld(make_scene(0, 12))
    _sorting_pass(world, lambda lab: 45.0 * lab.direction)
    assert world.misses >= 2 and len(world.parts) >= 2
    paper = SimWorld(make_scene(0, 12, angles="paper"))
    _sorting_pass(paper, lambda lab: 45.0 * lab.direction)
    assert paper.parts == () and paper.misses == 0


def test_camera_renders_while_the_arm_works_in_another_thread() -> None:
    """The camera thread sees the tool move; the arm thread empties the table; no races."""
    world = SimWorld(make_scene(3, 4))
    camera = SimCamera(world, 640, 512, fps=None)
    arm = _arm(world, time_scale=0.02)
    mapping = camera.mapping()
    labels = camera.annotations()
    seen: list[Pose] = []
    errors: list[BaseException] = []
    done = threading.Event()

    def watch() -> None:
        try:
            with camera:
                while not done.is_set():
                    seen.append(camera.grab(timeout_s=1.0).meta["tool"])
        except BaseException as exc:
            errors.append(exc)

    watcher = threading.Thread(target=watch)
    watcher.start()
    try:
        for lab in labels:
            x, y, w, h = lab.bbox_xywh
            u, v = x + w / 2 - 0.5, y + h / 2 - 0.5
            px, py = mapping.pixel_to_table([[u, v]])[0]
            r = mapping.gripper_angle(u, v, lab.angle_deg)
            drop = world.bins[CATEGORIES[lab.category]]
            arm.pick_and_place(Pose(px, py, -50.0, r), Pose(*drop, 0.0), PickParams(dwell_s=0.1))
    finally:
        done.set()
        watcher.join(5.0)
    assert not errors and not watcher.is_alive()
    assert world.parts == () and sum(world.bin_counts.values()) == 4
    assert len({(p.x, p.y) for p in seen}) > 10  # the frames showed the arm on its way


@pytest.mark.parametrize("length", [5.0, 150.0, 600.0])
def test_speed_profile_is_continuous_and_ends_at_the_target(length: float) -> None:
    from sorter_gui.sim.arm import profile_distance, segment_time

    total = segment_time(length, 200.0, 200.0)
    ts = [total * i / 400 for i in range(401)]
    s = [profile_distance(length, 200.0, 200.0, t) for t in ts]
    assert s[0] == 0.0 and s[-1] == pytest.approx(length)
    steps = [b - a for a, b in itertools.pairwise(s)]
    assert min(steps) >= 0.0
    assert max(steps) <= 200.0 * total / 400 + 1e-9  # never faster than the set speed


def test_a_jump_lifts_travels_high_and_descends() -> None:
    world, _ = _one_part_world()
    seen: list[Pose] = []
    arm = _arm(world, time_scale=0.02, jump_height_mm=20.0, on_pose=seen.append)
    arm.move_to(Pose(220.0, -60.0, -40.0, 0.0), MoveMode.MOVL)
    seen.clear()
    arm.move_to(Pose(220.0, 60.0, -40.0, 0.0), MoveMode.JUMP)
    middle = [p for p in seen if -30.0 < p.y < 30.0]
    assert middle and all(p.z == pytest.approx(-20.0) for p in middle)
    assert max(p.z for p in seen) == pytest.approx(-20.0)


def test_the_wrist_stays_inside_its_range_during_a_big_turn() -> None:
    seen: list[Pose] = []
    world, _ = _one_part_world()
    arm = _arm(world, time_scale=0.1, on_pose=seen.append)
    arm.move_to(Pose(220.0, 0.0, 0.0, 130.0), MoveMode.MOVL)
    seen.clear()
    arm.move_to(Pose(220.0, 0.0, 0.0, -130.0), MoveMode.MOVL)  # the short way is through 180
    assert len(seen) > 5
    assert all(arm.limits.violation(p) is None for p in seen)
    assert any(abs(p.r) < 30.0 for p in seen)  # it turned back through 0, not through 180
    assert arm.pose().r == pytest.approx(-130.0)


def test_a_dropped_link_mid_cycle_then_reconnect_reports_the_grasp() -> None:
    world, part = _one_part_world(30.0)
    arm = _arm(world, time_scale=0.02)
    r = gripper_r_for_part(part.angle_deg)
    errors: list[BaseException] = []

    def cycle() -> None:
        try:
            arm.pick_and_place(
                Pose(part.x_mm, part.y_mm, -50.0, r), Pose(190.0, -165.0, -20.0), PickParams()
            )
        except BaseException as exc:
            errors.append(exc)

    worker = threading.Thread(target=cycle)
    worker.start()
    wait_until(lambda: world.held is not None, 5.0, "the part in the gripper")
    arm.drop_link()
    worker.join(5.0)
    assert len(errors) == 1 and isinstance(errors[0], ArmLinkError)
    with pytest.raises(ArmLinkError):
        arm.pose()  # reads go over the link too
    recovery = arm.reconnect()
    assert not recovery.operation_finished and recovery.gripper is GripperState.CLOSED
    assert recovery.serial == SIM_SERIAL and world.held == part  # the part is in the gripper
    arm.set_gripper(GripperState.OPEN)  # the operator lets it go; the link works again
    assert world.held is None


def test_the_simulated_arm_has_a_fixed_serial_and_refuses_another_binding() -> None:
    arm = SimArm(SimWorld(), time_scale=FAST)
    assert arm.identity().serial == SIM_SERIAL
    arm.expect_serial("EMU-0001", by="calibration cal.json")
    with pytest.raises(ArmIdentityError, match=r"cal\.json was made with arm #EMU-0001"):
        arm.connect()
    assert not arm.is_connected
