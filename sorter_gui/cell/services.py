"""The running cell: every service with its thread, started and stopped together."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

from sorter_gui.cell.arm_service import ArmService
from sorter_gui.cell.backends import (
    CellParts,
    describe_detector,
    fiducial_mask,
    job_settings,
    make_arm,
    make_detector,
    make_parts,
    records_file,
    table_part_names,
)
from sorter_gui.cell.camera_service import CameraService
from sorter_gui.cell.detector_service import DetectorService
from sorter_gui.cell.job_service import JobService
from sorter_gui.cell.log_bridge import LogBridge
from sorter_gui.cell.planner_service import PlannerService, plan_function
from sorter_gui.cell.records import JobRecords
from sorter_gui.config import AppConfig, ConfigError
from sorter_gui.hardware.backend import arm_backend

log = logging.getLogger(__name__)


@dataclass
class CellServices:
    parts: CellParts
    config_path: Path | None
    camera: CameraService
    detector: DetectorService
    planner: PlannerService
    arm: ArmService
    job: JobService
    records: JobRecords | None
    log_bridge: LogBridge
    config_source: Path | None = None  # the file the config came from (first save copies it)

    def start(self) -> None:
        self.log_bridge.install()
        self.camera.add_frame_listener(self.detector.submit)
        self.arm.start()
        self.detector.start()
        self.planner.start()
        self.job.start_thread()
        self.camera.start()

    def shutdown(self) -> None:
        """Stop the job, then every thread (camera last but one, the arm last)."""
        self.job.shutdown()
        self.planner.stop()
        self.camera.stop()
        self.detector.stop()
        self.arm.stop()
        if self.records is not None:
            self.records.close()
        self.log_bridge.uninstall()

    def apply_config(self, config: AppConfig) -> list[str]:
        """Saved settings, used by the running cell from now on: the planner, the job's
        parameters, the parts and their bins (the simulated table's bins move too), the records
        file (the next job's record holds the new config), the detector and the arm's speed.
        Returns what waits for the next start."""
        old = self.parts.config
        # everything that can refuse the config first (ConfigError), before anything changes
        detector = self.parts.detector
        if _detector_inputs(config) != _detector_inputs(old):
            detector = make_detector(config)
        parts = make_parts(config, detector)
        world = self.parts.world
        names = table_part_names(config, parts, world) if world is not None else ()
        if world is not None:
            try:
                world.set_catalogue(names, parts.bin_points(), parts.bin_names)
            except ValueError as exc:  # a bin out of the simulated arm's (started) limits
                raise ConfigError(f"bins: {exc}") from None
        self.parts.config = config
        self.parts.bins = parts.bins
        self.parts.parts = parts
        self.planner.config = config.planner
        self.job.plan_fn = plan_function(config.planner)
        self.job.settings = job_settings(
            config, self.parts.mapping, parts, world, self.parts.detector
        )
        if records_file(config) != records_file(old):
            if self.records is not None:
                self.records.close()
            self.records = JobRecords(records_file(config))
            self.job.records = self.records
            log.info("job records now go to %s", self.records.path)
        if detector is not self.parts.detector:
            self.parts.detector = detector
            self.detector.set_detector(detector)
        if config.arm.speed_mm_s != old.arm.speed_mm_s:
            # set on the driver whether or not the arm is connected yet: a speed saved while it
            # connects must not be lost
            speed = config.arm.speed_mm_s
            self.arm.call(lambda arm: arm.set_speed(speed), f"speed {speed:g} mm/s", operator=False)
        later = [
            name
            for name, a, b in (
                ("camera", config.camera, old.camera),
                ("calibration", config.calibration, old.calibration),
                ("sim", config.sim, old.sim),
            )
            if a != b
        ]
        moved = {"speed_mm_s", "table_z_mm", "approach_z_mm", "gripper_dwell_s"}
        arm_now, arm_before = config.arm.model_dump(), old.arm.model_dump()
        later += [
            f"arm.{key}"
            for key in arm_now
            if key not in moved and arm_now[key] != arm_before.get(key)
        ]
        return later

    def detector_description(self) -> tuple[str, str]:
        """The detector in use: a short name and the full one (model file)."""
        return describe_detector(self.parts.detector, self.parts.config)

    def list_ports(self) -> list[str]:
        return arm_backend(self.parts.config.arm.backend).list_ports()


def _detector_inputs(config: AppConfig) -> tuple[object, ...]:
    """What the detector is built from: a colour or a bin changes none of it."""
    names = config.part_names
    rules = tuple(config.classic_rule(n) for n in names or ())
    return (config.detector, names, rules)


def make_services(
    parts: CellParts,
    config_path: Path | None,
    preview_width: int = 1280,
    config_source: Path | None = None,
) -> CellServices:
    """``config_path``: where the settings dialog saves; ``config_source``: the file the
    config was read from, copied (comments and all) when ``config_path`` does not exist yet."""
    config = parts.config
    records = JobRecords(records_file(config))
    camera = CameraService(parts.camera, preview_width=preview_width)
    detector = DetectorService(parts.detector, mask=fiducial_mask(parts))
    planner = PlannerService(config.planner)
    factory = None
    if arm_backend(config.arm.backend).reconnects:

        def factory(port: str | None):
            return make_arm(config, None, port)

    arm = ArmService(parts.arm, factory=factory)
    if parts.pose_feed is not None:
        arm.follow(parts.pose_feed.subscribe)
    job = JobService(
        parts.job_settings(),
        camera,
        detector,
        arm,
        plan_function(config.planner),
        records,
        world=parts.world if arm_backend(config.arm.backend).table is not None else None,
    )
    return CellServices(
        parts, config_path, camera, detector, planner, arm, job, records, LogBridge(), config_source
    )
