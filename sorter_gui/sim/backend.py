"""The simulated camera and arm as backends (entry points ``sim`` in ``sorter_gui.cameras`` and
``sorter_gui.arms``): both share one :class:`SimWorld`, the table the cell builds first."""

from __future__ import annotations

from sorter_gui.config import AppConfig, ArmConfig, CameraConfig, ConfigError
from sorter_gui.domain.catalogue import CatalogueError
from sorter_gui.hardware.backend import (
    ArmBackend,
    BackendContext,
    CameraBackend,
    SimulatedTable,
    TableLayout,
)
from sorter_gui.sim.arm import SimArm
from sorter_gui.sim.camera import SimCamera
from sorter_gui.sim.hostile import make_hostile_scene, settings_from_config
from sorter_gui.sim.jaws import Jaws
from sorter_gui.sim.looks import check_renderable
from sorter_gui.sim.marks import DEFAULT_FIDUCIALS_MM
from sorter_gui.sim.scene_file import SceneFileError, read_scene_file
from sorter_gui.sim.world import DEFAULT_BINS, SimWorld, make_scene


def make_table(config: AppConfig, layout: TableLayout) -> SimWorld:
    """The simulated table of the cell's parts and bins (a :class:`ConfigError` naming the
    parts it cannot draw, a bad ``sim.parts`` or a bad ``sim.scene`` file). ``[sim] table``
    chooses today's table (``apart``) or the hostile one, whose features each have their key.
    Its fiducials are ``calibration.fiducials``, else the simulated cell's own set."""
    try:
        names = check_renderable(layout.part_names, layout.where)
    except CatalogueError as exc:
        raise ConfigError(str(exc)) from None
    sim = config.sim
    settings = settings_from_config(sim)
    limits = config.arm.limits.build()
    try:
        if sim.scene is not None:
            scene = read_scene_file(sim.scene)
        elif settings.plain:
            scene = make_scene(seed=sim.seed, parts=sim.parts, angles=sim.angles, names=names)
        else:
            scene = make_hostile_scene(
                sim.seed, sim.parts, settings, angles=sim.angles, names=names, limits=limits
            )
    except SceneFileError as exc:
        raise ConfigError(f"sim.scene: {exc}") from None
    except ValueError as exc:
        raise ConfigError(f"sim.parts = {sim.parts}: {exc}") from None
    arm = config.arm
    marks = config.calibration.fiducials
    fingers = Jaws(arm.jaw_width_mm, arm.jaw_thickness_mm, arm.jaw_opening_mm)
    return SimWorld(
        scene,
        bins=dict(layout.bins),
        limits=limits,
        part_names=names,
        part_bins=dict(layout.part_bins),
        jaws=fingers if settings.fingers else None,
        settings=settings,
        fiducials_mm=DEFAULT_FIDUCIALS_MM if marks is None else marks,
        fiducial_radius_mm=config.calibration.fiducial_radius_mm,
    )


def _world(table: SimulatedTable | None) -> SimWorld | None:
    # only the simulated table is ever handed to the simulated devices (make_table above)
    return table if isinstance(table, SimWorld) else None


def create_camera(config: CameraConfig, context: BackendContext) -> SimCamera:
    """The camera over the cell's table (a fresh demo table of 12 parts on its own)."""
    world = _world(context.table) or SimWorld(make_scene(seed=0, parts=12))
    size = {k: v for k, v in (("width", config.width), ("height", config.height)) if v}
    return SimCamera(world, fps=config.fps, **size)


def create_arm(config: ArmConfig, context: BackendContext) -> SimArm:
    world = _world(context.table)
    if world is None:
        raise ConfigError("arm.backend 'sim' needs the simulated camera (camera.backend 'sim')")
    return SimArm(
        world,
        limits=config.limits.build(),
        speed_mm_s=config.speed_mm_s,
        time_scale=config.time_scale,
        acceleration_mm_s2=config.acceleration_mm_s2,
        jump_height_mm=config.jump_height_mm,
        on_pose=context.on_pose,
    )


CAMERA = CameraBackend(
    create=create_camera, settle_s=0.0, table=make_table, check_parts=check_renderable
)
ARM = ArmBackend(
    create=create_arm,
    table=make_table,
    default_bins=DEFAULT_BINS,
    live_poses=True,
    list_ports=lambda: ["sim"],
)
