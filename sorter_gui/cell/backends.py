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

from sorter_gui import paths
from sorter_gui.calibration.drift import DriftSettings
from sorter_gui.calibration.fiducial_mask import FiducialMask
from sorter_gui.calibration.mapping import PlanarMapping
from sorter_gui.calibration.store import (
    ArmIdentity,
    CalibrationFileError,
    CameraIdentity,
    load_calibration,
)
from sorter_gui.cell.cell_catalogue import CellCatalogue, cell_catalogue
from sorter_gui.cell.grasp_room import RoomSettings
from sorter_gui.cell.job import JobSettings
from sorter_gui.cell.tasks import Point3
from sorter_gui.config import AppConfig, ConfigError
from sorter_gui.domain.arm import ArmError, Pose
from sorter_gui.domain.catalogue import PAPER_PARTS, Catalogue, CatalogueError
from sorter_gui.hardware.arm import Arm
from sorter_gui.hardware.backend import (
    BackendContext,
    KnowsOwnMapping,
    PrintedFiducials,
    SimulatedTable,
    TableLayout,
    arm_backend,
    camera_backend,
)
from sorter_gui.hardware.camera import Camera
from sorter_gui.hardware.camera_factory import make_camera
from sorter_gui.planning.grasp_clearance import JawGeometry
from sorter_gui.vision.detection import Detector
from sorter_gui.vision.detector_backends import detector_backend, model_file
from sorter_gui.vision.operating_point import DEFAULT_THRESHOLD

log = logging.getLogger(__name__)


def records_file(config: AppConfig) -> Path:
    """The job records file: ``job.records``, else the one in the user's data folder."""
    return config.job.records if config.job.records is not None else paths.records_file()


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
    world: SimulatedTable | None = None  # the simulated table, where the cell has one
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
        return job_settings(self.config, self.mapping, self.parts, self.world, self.detector)


def force_sim(config: AppConfig) -> AppConfig:
    """``--sim``: the simulated camera and arm, whatever the file says."""
    return config.model_copy(
        update={
            "camera": config.camera.model_copy(update={"backend": "sim"}),
            "arm": config.arm.model_copy(update={"backend": "sim"}),
        }
    )


def table_layout(config: AppConfig, parts: CellCatalogue) -> TableLayout:
    """The cell's parts and bins as the simulated table takes them."""
    where = "parts" if config.parts else f"detector.model {model_file(config)} (its parts)"
    return TableLayout(parts.names, parts.bin_points(), parts.bin_names, where)


def table_part_names(
    config: AppConfig, parts: CellCatalogue, table: SimulatedTable
) -> tuple[str, ...]:
    """The cell's parts when the simulated table can show each; else a :class:`ConfigError`
    naming the parts it cannot show and those it can."""
    layout = table_layout(config, parts)
    try:
        return table.check_parts(layout.part_names, layout.where)
    except CatalogueError as exc:
        raise ConfigError(str(exc)) from None


def make_table(config: AppConfig, parts: CellCatalogue) -> SimulatedTable | None:
    """The simulated table of the cell's parts and bins, where the camera or the arm has one."""
    make = camera_backend(config.camera.backend).table or arm_backend(config.arm.backend).table
    return None if make is None else make(config, table_layout(config, parts))


def make_arm(
    config: AppConfig,
    table: SimulatedTable | None = None,
    port: str | None = None,
    feed: PoseFeed | None = None,
) -> Arm:
    """The arm ``arm.backend`` names (``port``: another serial port than ``arm.port``)."""
    arm_cfg = config.arm if port is None else config.arm.model_copy(update={"port": port})
    on_pose = None if feed is None else feed.publish
    context = BackendContext(app=config, table=table, on_pose=on_pose)
    return arm_backend(arm_cfg.backend).create(arm_cfg, context)


def make_detector(config: AppConfig) -> Detector:
    """The detector ``detector.kind`` names (:mod:`sorter_gui.vision.detector_backends`)."""
    return detector_backend(config.detector.kind)(config)


#: how the status bar names where a detector's network runs
RUNTIME_NAMES = {"torch": "PyTorch", "onnxruntime": "ONNX Runtime"}


def describe_detector(detector: Detector, config: AppConfig) -> tuple[str, str]:
    """The detector in use, short (for a status bar) and in full (for a tooltip)."""
    if detector.name == "diffddet":
        model = Path(model_file(config))
        on = RUNTIME_NAMES.get(detector.runtime, detector.runtime)
        return f"DiffDDet {model.name} ({on})", f"DiffDDet from {model}, its network on {on}"
    if config.detector.kind == "diffddet":
        return (
            "classical (DiffDDet fallback)",
            f"the classical detector: the DiffDDet model {model_file(config)} is not used"
            " (the log says why)",
        )
    return "classical", "the classical detector (OpenCV)"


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
    if isinstance(camera, KnowsOwnMapping):
        log.info("calibration: the simulated camera's known mapping (no calibration configured)")
        return camera.mapping()
    raise ConfigError(
        "calibration: no calibration file or homography configured "
        "(run sorter-calibrate, or set calibration.file)"
    )


def make_parts(config: AppConfig, detector: Detector) -> CellCatalogue:
    """The cell's parts and bins for this detector (the arm's default bins, the simulated
    table's, where the config gives none)."""
    return cell_catalogue(config, detector.part_names, arm_backend(config.arm.backend).default_bins)


def make_bins(
    config: AppConfig,
    table: SimulatedTable | None = None,
    part_names: tuple[str, ...] | None = None,
) -> dict[str, Point3]:
    """{part: drop point} of the config's parts (else ``part_names``, else the paper's); with
    a simulated ``table``, the arm's default bins where the config gives none."""
    defaults = arm_backend(config.arm.backend).default_bins
    names = config.part_names or part_names or PAPER_PARTS
    return cell_catalogue(config, names, defaults if table is not None else None).bins


def drift_settings(config: AppConfig, table: SimulatedTable | None) -> DriftSettings | None:
    """The fiducials the job checks the camera against: ``calibration.fiducials``, else those
    printed on the simulated table; None (no check) where there are none."""
    cal = config.calibration
    marks, radius = cal.fiducials, cal.fiducial_radius_mm
    if marks is None and isinstance(table, PrintedFiducials):
        marks, radius = list(table.fiducials_mm), table.fiducial_radius_mm
    if not marks:
        return None
    return DriftSettings(tuple(marks), radius, cal.drift_tolerance_px)


def fiducial_mask(parts: CellParts) -> FiducialMask | None:
    """The cell's fiducials where its calibration puts them, kept out of live detection and
    Teach's pre-labels (the job keeps them out where its own mapping puts them)."""
    drift = drift_settings(parts.config, parts.world)
    if drift is None:
        return None
    return FiducialMask(drift.fiducials_mm, drift.radius_mm, parts.mapping)


def job_settings(
    config: AppConfig,
    mapping: PlanarMapping,
    parts: CellCatalogue,
    table: SimulatedTable | None = None,
    detector: Detector | None = None,
) -> JobSettings:
    """What a job is given; ``table``: the simulated table (its fiducials, where the config
    names none); ``detector``: the one in use (its own score threshold)."""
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
        room=room_settings(config, detector),
        max_pushes=config.job.singulation_pushes,
        drift=drift_settings(config, table),
        on_drift=config.job.on_drift,
        look_from=config.job.look_from,
    )


def operating_score(config: AppConfig, detector: Detector | None) -> float:
    """The score below which a detection is an obstacle, never a part: ``[detector]
    score_threshold`` where set, else the detector's own (a model's operating point), else
    0.5 (the classical detector keeps every score)."""
    if config.detector.score_threshold is not None:
        return config.detector.score_threshold
    own = getattr(detector, "score_threshold", None)
    return float(own) if own else DEFAULT_THRESHOLD


def room_settings(config: AppConfig, detector: Detector | None = None) -> RoomSettings:
    """How the job judges a grasp's room: the jaws of ``[arm]``, the arm's limits, the
    detector's operating score, the grasp tolerance and foreground test of ``[job]``."""
    arm = config.arm
    return RoomSettings(
        jaws=JawGeometry(arm.jaw_width_mm, arm.jaw_thickness_mm, arm.jaw_opening_mm),
        limits=arm.limits.build(),
        operating_score=operating_score(config, detector),
        tolerance_deg=config.job.grasp_tolerance_deg,
        foreground=config.job.foreground_check,
    )


def build_cell(config: AppConfig) -> CellParts:
    """Everything from the config, nothing opened or connected yet."""
    detector = make_detector(config)
    parts = make_parts(config, detector)
    table = make_table(config, parts)
    camera = make_camera(config.camera, context=BackendContext(app=config, table=table))
    feed = PoseFeed() if arm_backend(config.arm.backend).live_poses else None
    arm = make_arm(config, table, feed=feed)
    mapping = make_mapping(config, camera, arm)
    return CellParts(config, camera, arm, detector, mapping, parts.bins, table, feed, parts)
