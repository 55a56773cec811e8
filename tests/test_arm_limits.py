from __future__ import annotations

import pytest

from sorter_gui.hardware.arm import ArmLimitError, ArmLimits, Pose, grasp_angle_error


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
