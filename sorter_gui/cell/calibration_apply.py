"""What a calibration session changes in the running cell, and what it takes from it.

:func:`session_for_cell` builds a :class:`CalibrationSession` from a running cell's services
(identities from the config and camera, the sim's marker switch and marker size, arm limits and
heights); when the engineer chooses "use for sorting", :func:`use_mapping_for_sorting` hands the
new mapping to the cell and its sorting job. The session itself never touches the cell.
"""

from __future__ import annotations

import dataclasses
import logging
from typing import TYPE_CHECKING

from PySide6.QtCore import QObject

from sorter_gui.calibration.mapping import PlanarMapping
from sorter_gui.cell.backends import setup_identity
from sorter_gui.cell.calibration_session import CalibrationSession
from sorter_gui.hardware.backend import DrawsToolMarker, camera_backend

if TYPE_CHECKING:
    from sorter_gui.cell.services import CellServices

log = logging.getLogger(__name__)


def session_for_cell(services: CellServices, parent: QObject | None = None) -> CalibrationSession:
    """A session for a running cell; "use for sorting" hands the mapping to the sorting job."""
    parts = services.parts
    config = parts.config
    camera_id, arm_id = setup_identity(config, parts.camera, parts.arm)
    world = parts.world
    show = None
    radius = None
    if world is not None:

        def show(visible: bool) -> None:
            world.tool_marker_visible = visible

        if isinstance(parts.camera, DrawsToolMarker):
            radius = parts.camera.tool_marker_radius_px()
    session = CalibrationSession(
        services.camera,
        services.arm,
        camera_identity=camera_id,
        arm_identity=arm_id,
        show_marker=show,
        marker_radius_px=radius,
        gripper_offset_deg=config.calibration.angle_offset_deg,
        limits=parts.arm.limits,
        touch_z_mm=config.arm.table_z_mm + 5.0,
        hover_z_mm=config.arm.approach_z_mm,
        settle_s=camera_backend(config.camera.backend).settle_s,
        parent=parent,
    )

    def use(mapping: PlanarMapping) -> None:
        if services.job.running:
            session.error.emit(
                "a sorting job is running: the new calibration applies to the next one"
            )
        use_mapping_for_sorting(services, mapping)

    session.mapping_ready.connect(use)
    return session


def use_mapping_for_sorting(services: CellServices, mapping: PlanarMapping) -> None:
    """Make ``mapping`` the cell's calibration and the one its sorting job plans with."""
    services.parts.mapping = mapping
    services.job.settings = dataclasses.replace(services.job.settings, mapping=mapping)
    log.info("the sorting job now uses the new calibration")
