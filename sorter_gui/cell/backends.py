"""Config → backends → the parts a sorting job needs (camera, arm, detector, mapping, bins).

Shared by ``sorter-job`` and ``sorter-gui``'s composition root; no threads here. The detector
comes first: the cell's parts are the config's ``[parts]`` (a model of other parts is refused),
else the detector's own (:mod:`sorter_gui.cell.cell_catalogue`); the simulated table then holds
those parts (refused when the renderer cannot draw one) and their bins.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sorter_gui import paths, shipped
from sorter_gui.calibration.mapping import PlanarMapping
from sorter_gui.calibration.store import (
    ArmIdentity,
    CalibrationFileError,
    CameraIdentity,
    load_calibration,
)
from sorter_gui.cell.cell_catalogue import CellCatalogue, cell_catalogue
from sorter_gui.cell.job import JobSettings
from sorter_gui.cell.tasks import Point3
from sorter_gui.config import AppConfig, ConfigError
from sorter_gui.domain.arm import ArmError, Pose
from sorter_gui.domain.catalogue import Catalogue, CatalogueError, check_catalogue
from sorter_gui.hardware.arm import Arm
from sorter_gui.hardware.camera import Camera
from sorter_gui.hardware.camera_factory import make_camera
from sorter_gui.vision.detection import Detector

log = logging.getLogger(__name__)


def records_file(config: AppConfig) -> Path:
    """The job records file: ``job.records``, else the one in the user's data folder."""
    return config.job.records if config.job.records is not None else paths.records_file()


def model_file(config: AppConfig) -> Path:
    """The DiffDDet checkpoint: ``detector.model``, else the one shipped with the package."""
    return config.detector.model if config.detector.model is not None else shipped.model_file()


class PoseFeed:
    """Tool poses as the driver moves (the simulated arm reports them from its own thread);
    thread-safe publish / subscribe, no Qt."""

    def __init__(self) -> None:
        self._subscribers: list[Callable[[Pose], None]] = []

    def subscribe(self, callback: Callable[[Pose], None]) -> None:
        self._subscribers.append(callback)

    def publish(self, pose: Pose) -> None:
        for callback in tuple(self._subscribers):
            callback(pose)


@dataclass
class CellParts:
    config: AppConfig
    camera: Camera
    arm: Arm
    detector: Detector
    mapping: PlanarMapping
    bins: dict[str, Point3]
    world: Any = None  # the SimWorld on the simulated cell
    pose_feed: PoseFeed | None = None  # live poses during motions, where the driver has them
    parts: CellCatalogue | None = None  # the cell's parts and bins (None: the detector's)

    def __post_init__(self) -> None:
        if self.parts is None:
            self.parts = cell_catalogue(self.config, self.detector.part_names, self.bins)

    @property
    def catalogue(self) -> Catalogue:
        """The cell's parts with their display colours, in the detector's class order."""
        assert self.parts is not None
        return self.parts.catalogue

    def job_settings(self) -> JobSettings:
        assert self.parts is not None
        return job_settings(self.config, self.mapping, self.parts)


def force_sim(config: AppConfig) -> AppConfig:
    """``--sim``: the simulated camera and arm, whatever the file says."""
    return config.model_copy(
        update={
            "camera": config.camera.model_copy(update={"backend": "sim"}),
            "arm": config.arm.model_copy(update={"backend": "sim"}),
        }
    )


def sim_part_names(config: AppConfig, parts: CellCatalogue) -> tuple[str, ...]:
    """The cell's parts when the simulated table can draw each; else a :class:`ConfigError`
    naming the parts it cannot draw and those it can."""
    from sorter_gui.sim.looks import check_renderable

    where = "parts" if config.parts else f"detector.model {model_file(config)} (its parts)"
    try:
        return check_renderable(parts.names, where)
    except CatalogueError as exc:
        raise ConfigError(str(exc)) from None


def make_world(config: AppConfig, parts: CellCatalogue | None = None) -> Any:
    """The simulated table of the cell's parts and bins (default: the paper's parts, the
    simulated cell's default bins)."""
    from sorter_gui import sim
    from sorter_gui.sim.world import DEFAULT_BINS

    if parts is None:
        parts = cell_catalogue(config, config.part_names or tuple(DEFAULT_BINS), DEFAULT_BINS)
    names = sim_part_names(config, parts)
    try:
        scene = sim.make_scene(
            seed=config.sim.seed, parts=config.sim.parts, angles=config.sim.angles, names=names
        )
    except ValueError as exc:
        raise ConfigError(f"sim.parts = {config.sim.parts}: {exc}") from None
    return sim.SimWorld(
        scene,
        bins=parts.bin_points(),
        limits=config.arm.limits.build(),
        part_names=names,
        part_bins=parts.bin_names,
    )


def make_arm(
    config: AppConfig, world: Any = None, port: str | None = None, feed: PoseFeed | None = None
) -> Arm:
    arm_cfg = config.arm
    if arm_cfg.backend == "sim":
        from sorter_gui.sim import SimArm

        if world is None:
            raise ConfigError("arm.backend 'sim' needs the simulated camera (camera.backend 'sim')")
        return SimArm(
            world,
            limits=arm_cfg.limits.build(),
            speed_mm_s=arm_cfg.speed_mm_s,
            time_scale=arm_cfg.time_scale,
            acceleration_mm_s2=arm_cfg.acceleration_mm_s2,
            jump_height_mm=arm_cfg.jump_height_mm,
            on_pose=None if feed is None else feed.publish,
        )
    from sorter_gui.hardware.dobot import DobotMagician

    return DobotMagician(
        port or arm_cfg.port,  # None: found by its USB id
        limits=arm_cfg.limits.build(),
        speed_mm_s=arm_cfg.speed_mm_s,
        acceleration_mm_s2=arm_cfg.acceleration_mm_s2,
        jump_height_mm=arm_cfg.jump_height_mm,
    )


def list_serial_ports() -> list[str]:
    """Serial devices for the arm panel's port chooser."""
    from serial.tools import list_ports

    return sorted(info.device for info in list_ports.comports())


def make_detector(config: AppConfig) -> Detector:
    """DiffDDet from ``detector.model`` (default: the shipped model); the classical detector
    when it is absent, does not load or is below ``detector.min_map50``. A model that loads but
    must never run (NaN weights, a recorded mAP that is not a finite number, a network too large
    to build) is a :class:`ConfigError`, not a fallback."""
    det = config.detector
    if det.kind == "diffddet":
        model = model_file(config)
        if not Path(model).is_file():
            log.warning("DiffDDet model %s not found: using the classical detector instead", model)
        elif (problem := _below_quality(model, det.min_map50)) is not None:
            log.warning(
                "DiffDDet model %s %s: using the classical detector instead", model, problem
            )
        else:
            from sorter_gui.vision.diffddet.checkpoint import PoisonedCheckpointError

            try:
                from sorter_gui.vision.diffddet import load_detector

                detector = load_detector(
                    model,
                    device=det.device,
                    steps=det.steps,
                    score_threshold=det.score_threshold,
                )
            except PoisonedCheckpointError as exc:
                raise ConfigError(f"detector.model: {exc}") from None
            except Exception as exc:  # any other failure to load falls back, loudly
                log.warning(
                    "DiffDDet model %s could not be loaded (%s): using the classical detector",
                    model,
                    exc,
                )
            else:
                check_model_parts(config, model, detector.part_names)
                log.info("detector: DiffDDet from %s", model)
                return detector
        return classic_detector(config, fallback_for=model)
    return classic_detector(config)


def check_model_parts(config: AppConfig, model: Path, parts: tuple[str, ...]) -> None:
    """A model whose parts are not the config's ``[parts]`` is refused, naming both lists."""
    configured = config.part_names
    if configured is None:
        return
    try:
        check_catalogue(parts, configured, model=f"the model {model}", config="[parts]")
    except CatalogueError as exc:
        raise ConfigError(f"detector.model: {exc}") from None


def classic_detector(config: AppConfig, fallback_for: Path | None = None) -> Detector:
    """The classical detector with a rule per part of ``[parts]`` (the paper's parts' rules
    without ``[parts]``). ``fallback_for``: the model it stands in for. A part with no rule is
    a :class:`ConfigError` naming it."""
    from sorter_gui.vision.classic import ClassicDetector

    names = config.part_names
    if names is None:
        log.info("detector: classical (the paper's parts)")
        return ClassicDetector()
    missing = [n for n in names if config.classic_rule(n) is None]
    if missing:
        instead = (
            f"the DiffDDet model {fallback_for} cannot be used (see the log) and "
            if fallback_for is not None
            else ""
        )
        raise ConfigError(
            f"parts.{missing[0]}.classic: {instead}the classical detector has no rule for "
            f"{', '.join(missing)}; expected a [parts.<name>.classic] table (hue, min_width_px, "
            "max_width_px) for each"
            + (", or a DiffDDet model of these parts" if fallback_for is not None else "")
        )
    rules = [config.classic_rule(n) for n in names]
    log.info("detector: classical (%s)", "; ".join(r.describe() for r in rules if r))
    return ClassicDetector(rules=[r for r in rules if r is not None])


def describe_detector(detector: Detector, config: AppConfig) -> tuple[str, str]:
    """The detector in use, short (for a status bar) and in full (for a tooltip)."""
    if detector.name == "diffddet":
        model = Path(model_file(config))
        return f"DiffDDet {model.name}", f"DiffDDet from {model}"
    if config.detector.kind == "diffddet":
        return (
            "classical (DiffDDet fallback)",
            f"the classical detector: the DiffDDet model {model_file(config)} is not used"
            " (the log says why)",
        )
    return "classical", "the classical detector (OpenCV)"


def _below_quality(model: Path, min_map50: float | None) -> str | None:
    """Why the checkpoint's recorded validation result is not good enough, or None."""
    if min_map50 is None:
        return None
    from sorter_gui.vision.diffddet.checkpoint import (
        PoisonedCheckpointError,
        read_checkpoint,
        recorded_val,
    )

    try:
        payload = read_checkpoint(model)
    except Exception as exc:  # unreadable: load_detector reports it properly
        log.debug("no recorded validation in %s: %s", model, exc)
        return None
    try:
        val = recorded_val(payload, model)
    except PoisonedCheckpointError as exc:
        raise ConfigError(f"detector.model: {exc}") from None
    recorded = val.get("category_direction_map50")
    if recorded is None:
        return "records no validation mAP50"
    if recorded < min_map50:
        return f"records validation mAP50 {recorded:.3f} < detector.min_map50 {min_map50:g}"
    return None


def setup_identity(
    config: AppConfig, camera: Camera, arm: Arm
) -> tuple[CameraIdentity, ArmIdentity]:
    """The (CameraIdentity, ArmIdentity) a calibration file is bound to: what the camera
    reports (serial and size once open), else what the config says; the arm's own serial
    number as the arm reports it (the DOBOT's once connected), never the port it is on."""
    info = camera.info()
    serial = info.get("serial") or config.camera.serial
    camera_id = CameraIdentity(
        name=str(info.get("name") or camera.name),
        serial=None if serial is None else str(serial),
        width=info.get("width") or config.camera.width,
        height=info.get("height") or config.camera.height,
    )
    try:
        arm_serial: str | None = arm.identity().serial
    except ArmError:  # not connected yet: bound when it connects (make_mapping)
        arm_serial = None
    return camera_id, ArmIdentity(name=arm.name, serial=arm_serial)


def _is_port_path(serial: str) -> bool:
    """Files made before the arm's serial number was recorded hold its port path instead."""
    return serial.startswith("/dev/") or serial.upper().startswith("COM")


def make_mapping(config: AppConfig, camera: Camera, arm: Arm) -> PlanarMapping:
    """The calibration: a file (refused when made with another camera or arm), else the
    config's homography, else (sim) the camera's own."""
    cal = config.calibration
    if cal.file is not None:
        if not Path(cal.file).is_file():
            raise ConfigError(
                f"calibration.file: {cal.file} not found (run sorter-calibrate to make it, or "
                "remove the key to use calibration.homography)"
            )
        camera_id, arm_id = setup_identity(config, camera, arm)
        try:
            calibration = load_calibration(cal.file, camera=camera_id, arm=arm_id)
        except CalibrationFileError as exc:
            raise ConfigError(f"calibration.file: {exc}") from None
        bound = calibration.arm.serial
        if bound is not None and _is_port_path(bound):
            log.warning(
                "calibration %s records the arm's port (%s), not its serial number: the arm is "
                "not checked; calibrate again to bind the file to the arm",
                cal.file,
                bound,
            )
        elif bound is not None and arm_id.serial is None:
            # the arm says who it is when it connects: connect() refuses another one
            arm.expect_serial(bound, by=f"calibration {Path(cal.file).name}")
        log.info("calibration from %s", cal.file)
        return calibration.mapping
    if cal.homography is not None:
        try:
            return PlanarMapping(cal.homography, gripper_offset_deg=cal.angle_offset_deg)
        except ValueError as exc:
            raise ConfigError(f"calibration.homography: {exc}") from None
    known = getattr(camera, "mapping", None)
    if callable(known):
        log.info("calibration: the simulated camera's known mapping (no calibration configured)")
        return known()
    raise ConfigError(
        "calibration: no calibration file or homography configured "
        "(run sorter-calibrate, or set calibration.file)"
    )


def make_parts(config: AppConfig, detector: Detector) -> CellCatalogue:
    """The cell's parts and bins for this detector (the simulated arm: the simulated table's
    default bins where the config gives none)."""
    from sorter_gui.sim.world import DEFAULT_BINS

    sim_bins = DEFAULT_BINS if config.arm.backend == "sim" else None
    return cell_catalogue(config, detector.part_names, sim_bins)


def make_bins(
    config: AppConfig, world: Any = None, part_names: tuple[str, ...] | None = None
) -> dict[str, Point3]:
    """{part: drop point} of the config's parts (else ``part_names``, else the paper's); with
    a simulated ``world``, its default bins where the config gives none."""
    from sorter_gui.sim.world import DEFAULT_BINS

    names = config.part_names or part_names or tuple(DEFAULT_BINS)
    return cell_catalogue(config, names, DEFAULT_BINS if world is not None else None).bins


def job_settings(config: AppConfig, mapping: PlanarMapping, parts: CellCatalogue) -> JobSettings:
    return JobSettings(
        mapping=mapping,
        bins=dict(parts.bins),
        part_names=parts.names,
        reject_bin=parts.reject,
        grip_z_mm=config.arm.table_z_mm,
        approach_z_mm=config.arm.approach_z_mm,
        dwell_s=config.arm.gripper_dwell_s,
        max_retries=config.job.max_retries,
        min_angle_confidence=config.job.min_angle_confidence,
        relooks=config.job.relooks,
        config_snapshot=config.model_dump(mode="json"),
    )


def build_cell(config: AppConfig) -> CellParts:
    """Everything from the config, nothing opened or connected yet."""
    detector = make_detector(config)
    parts = make_parts(config, detector)
    simulated = "sim" in (config.camera.backend, config.arm.backend)
    world = make_world(config, parts) if simulated else None
    camera = make_camera(config.camera, world=world)
    feed = PoseFeed() if config.arm.backend == "sim" else None
    arm = make_arm(config, world, feed=feed)
    mapping = make_mapping(config, camera, arm)
    return CellParts(config, camera, arm, detector, mapping, parts.bins, world, feed, parts)
