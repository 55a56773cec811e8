"""The simulated cell: one shared table (``SimWorld``), the camera that renders it
(``SimCamera``), the arm that picks from it (``SimArm``) and the synthetic-image renderer
(``sorter_gui.sim.synth.synth_sample``). No Qt here."""

from __future__ import annotations

from sorter_gui.sim.arm import SimArm
from sorter_gui.sim.camera import SimCamera
from sorter_gui.sim.geometry import CameraGeometry, CameraMount
from sorter_gui.sim.synth import PartAnnotation, synth_sample
from sorter_gui.sim.world import SimPart, SimScene, SimWorld, WorldSnapshot, make_scene

__all__ = [
    "CameraGeometry",
    "CameraMount",
    "PartAnnotation",
    "SimArm",
    "SimCamera",
    "SimPart",
    "SimScene",
    "SimWorld",
    "WorldSnapshot",
    "make_scene",
    "synth_sample",
]
