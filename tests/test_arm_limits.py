from __future__ import annotations

import pytest

from sorter_gui.domain.angles import grasp_angle_error
from sorter_gui.domain.arm import ArmLimitError, ArmLimits, MoveMode, Pose


def test_reachable_pose_passes() -> None:
    ArmLimits().check(Pose(200, 0, -40, 0))


@pytest.mark.parametrize(
    ("pose", "limit"),
    [
        (Pose(50, 0, 0, 0), "min_radius_mm"),
        (Pose(400, 0, 0, 0), "max_radius_mm"),
        (Pose(200, 0, -200, 0), "min_z_mm"),
        (Pose(200, 0, 500, 0), "max_z_mm"),
        (Pose(200, 0, 0, 170), "rotation j4"),
        (Pose(float("nan"), 0, 0, 0), "finite"),
    ],
)
def test_refusals_name_the_limit(pose: Pose, limit: str) -> None:
    with pytest.raises(ArmLimitError, match=limit):
        ArmLimits().check(pose)


def test_fit_rotation_uses_gripper_symmetry() -> None:
    fitted = ArmLimits().fit_rotation(Pose(200, 0, 0, 170))
    assert fitted.r == pytest.approx(-10)
    assert grasp_angle_error(fitted.r, 170) == pytest.approx(0)


def test_base_rotation_range_is_a_limit() -> None:
    with pytest.raises(ArmLimitError, match=r"base rotation 177\.1 deg outside"):
        ArmLimits().check(Pose(-200, 10, 0, 0))
    ArmLimits(min_base_deg=-180, max_base_deg=180).check(Pose(-200, 10, 0, 177))


def test_a_linear_move_is_checked_along_its_whole_segment() -> None:
    limits = ArmLimits()
    # the case: both ends at radius 200, the line between them 5 mm from the base axis
    problem = limits.segment_violation(Pose(200, 0, 0, 0), Pose(-200, 10, 0, 0))
    assert problem is not None and "passes 5.0 mm from the base axis < min_radius_mm" in problem
    # both ends reachable (radius 180, base +-56 deg), the middle at radius 100
    problem = limits.segment_violation(Pose(100, 150, 0, 0), Pose(100, -150, 0, 0))
    assert problem is not None and "passes 100.0 mm" in problem
    assert limits.segment_violation(Pose(200, 100, 0, 0), Pose(200, -100, -40, 0)) is None


def test_a_linear_move_may_not_sweep_the_base_out_of_its_range() -> None:
    wide = ArmLimits(min_base_deg=-170, max_base_deg=170)
    start, end = Pose(-250, 80, 0, 162), Pose(-250, -80, 0, -162)  # ends at +-162 deg
    assert wide.violation(start) is None and wide.violation(end) is None
    problem = wide.segment_violation(start, end)
    assert problem is not None and "turns the base through" in problem
    with pytest.raises(ArmLimitError, match="turns the base"):
        wide.check_move(start, end, MoveMode.MOVL)
    wide.check_move(start, end, MoveMode.MOVJ)  # joint-interpolated: j1 goes the other way


def test_a_jump_is_checked_at_its_lift_height() -> None:
    limits = ArmLimits()
    a, b = Pose(200, 0, 120, 0), Pose(250, 0, 120, 0)
    limits.check_move(a, b, MoveMode.JUMP, lift_z=140)
    with pytest.raises(ArmLimitError, match=r"jump lift at z 160.0 mm: z 160.0 mm > max_z_mm"):
        limits.check_move(a, b, MoveMode.JUMP, lift_z=160)
    with pytest.raises(ArmLimitError, match="not a finite number"):
        limits.check_move(a, b, MoveMode.JUMP, lift_z=float("inf"))


@pytest.mark.parametrize(
    "bad",
    [
        {"min_radius_mm": 300, "max_radius_mm": 200},
        {"max_z_mm": float("nan")},
        {"min_base_deg": -200},
        {"min_j4_deg": 10, "max_j4_deg": 10},
    ],
)
def test_inconsistent_limits_are_refused(bad: dict) -> None:
    with pytest.raises(ValueError, match="ArmLimits"):
        ArmLimits(**bad)
