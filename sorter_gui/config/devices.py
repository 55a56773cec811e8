"""The device sections: ``[camera]``, ``[arm]`` (with ``[arm.limits]``)."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, model_validator

from sorter_gui.config.loading import ArmBackendName, CameraBackendName, StrictModel, field_error
from sorter_gui.domain.arm import ArmLimits, Pose

MAX_IMAGE_SIDE = 16384  # pixels: above every industrial camera, still allocatable for a frame


class CameraConfig(StrictModel):
    backend: CameraBackendName = "sim"
    serial: str | None = None
    folder: Path | None = None
    fps: float = Field(17.0, gt=0, le=200)
    exposure_us: float | None = Field(None, gt=0)
    gain_db: float | None = None
    width: int | None = Field(None, gt=0, le=MAX_IMAGE_SIDE)
    height: int | None = Field(None, gt=0, le=MAX_IMAGE_SIDE)
    basler_settings: Path | None = Field(
        None, description="basler only: app-level settings TOML (sorter-camera --save-settings)"
    )


# How far above the table plane (arm.table_z_mm) every height a move travels at must be.
TABLE_CLEARANCE_MM = 5.0
_DOBOT = ArmLimits()


class ArmLimitsConfig(StrictModel):
    """``[arm.limits]``: the arm's workspace (the defaults are a DOBOT Magician's)."""

    min_radius_mm: float = Field(_DOBOT.min_radius_mm, ge=0, le=2000)
    max_radius_mm: float = Field(_DOBOT.max_radius_mm, gt=0, le=2000)
    min_z_mm: float = Field(_DOBOT.min_z_mm, ge=-1000, le=1000)
    max_z_mm: float = Field(_DOBOT.max_z_mm, ge=-1000, le=1000)
    min_base_deg: float = Field(_DOBOT.min_base_deg, ge=-180, le=180)
    max_base_deg: float = Field(_DOBOT.max_base_deg, ge=-180, le=180)
    min_j4_deg: float = Field(_DOBOT.min_j4_deg, ge=-360, le=360)
    max_j4_deg: float = Field(_DOBOT.max_j4_deg, ge=-360, le=360)

    @model_validator(mode="after")
    def _ranges(self) -> ArmLimitsConfig:
        for low, high in (
            ("min_radius_mm", "max_radius_mm"),
            ("min_z_mm", "max_z_mm"),
            ("min_base_deg", "max_base_deg"),
            ("min_j4_deg", "max_j4_deg"),
        ):
            if getattr(self, low) >= getattr(self, high):
                raise field_error(
                    (low,), f"must be below {high} ({getattr(self, high):g})", getattr(self, low)
                )
        return self

    def build(self) -> ArmLimits:
        return ArmLimits(**self.model_dump())


class ArmConfig(StrictModel):
    backend: ArmBackendName = "sim"
    port: str | None = None
    speed_mm_s: float = Field(200.0, gt=0, le=500)
    acceleration_mm_s2: float = Field(200.0, gt=0, le=1000)
    jump_height_mm: float = Field(20.0, ge=0, le=100)
    table_z_mm: float = Field(-50.0, ge=-150, le=150)
    approach_z_mm: float = Field(-20.0, ge=-150, le=150)
    gripper_dwell_s: float = Field(0.3, ge=0, le=5)
    jaw_width_mm: float = Field(7.0, gt=0, le=50, description="each jaw, along the part")
    jaw_thickness_mm: float = Field(2.5, gt=0, le=20, description="each jaw, across the part")
    jaw_opening_mm: float = Field(11.0, gt=0, le=60, description="between the open jaws")
    time_scale: float = Field(
        1.0, gt=0, le=100, description="sim only: 0.01 runs motions 100x faster"
    )
    limits: ArmLimitsConfig = ArmLimitsConfig()

    @model_validator(mode="after")
    def _heights(self) -> ArmConfig:
        """Every height a pick travels at is inside the z range and clear of the table."""
        lim = self.limits
        table = self.table_z_mm
        if not lim.min_z_mm <= table <= lim.max_z_mm:
            raise field_error(
                ("table_z_mm",),
                f"must be inside the arm's z range [arm.limits.min_z_mm {lim.min_z_mm:g}, "
                f"arm.limits.max_z_mm {lim.max_z_mm:g}] (the gripper closes at this height)",
                table,
            )
        if self.approach_z_mm < table + TABLE_CLEARANCE_MM:
            raise field_error(
                ("approach_z_mm",),
                f"must be at least {TABLE_CLEARANCE_MM:g} mm above arm.table_z_mm ({table:g})",
                self.approach_z_mm,
            )
        if self.approach_z_mm > lim.max_z_mm:
            raise field_error(
                ("approach_z_mm",),
                f"must be at most arm.limits.max_z_mm ({lim.max_z_mm:g})",
                self.approach_z_mm,
            )
        if self.approach_z_mm + self.jump_height_mm > lim.max_z_mm:
            raise field_error(
                ("jump_height_mm",),
                f"a jump from arm.approach_z_mm ({self.approach_z_mm:g}) would lift to "
                f"{self.approach_z_mm + self.jump_height_mm:g} mm, above arm.limits.max_z_mm "
                f"({lim.max_z_mm:g})",
                self.jump_height_mm,
            )
        return self

    def bin_problem(self, x: float, y: float, z: float) -> tuple[str | None, str] | None:
        """(key, message) of what is wrong with a bin at (x, y, z) for this arm, or None (key
        None: the bin's position as a whole): inside the reach and base range, its drop height
        clear of the table and in the z range, and the jump to it inside the z range."""
        lim = self.limits.build()
        problem = lim.violation(Pose(x, y, z))
        if problem is not None and not problem.startswith("z "):
            return None, f"at ({x:g}, {y:g}) out of the arm's reach: {problem}"
        if z < self.table_z_mm + TABLE_CLEARANCE_MM:
            return "z_mm", (
                f"must be at least {TABLE_CLEARANCE_MM:g} mm above arm.table_z_mm "
                f"({self.table_z_mm:g})"
            )
        if problem is not None:
            return "z_mm", f"out of the arm's reach: {problem}"
        lift = max(z, self.approach_z_mm) + self.jump_height_mm
        if lift > lim.max_z_mm:
            return "z_mm", (
                f"a jump to this bin would lift to {lift:g} mm, above arm.limits.max_z_mm "
                f"({lim.max_z_mm:g})"
            )
        return None
