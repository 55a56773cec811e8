"""What a camera or arm backend is to the cell: a factory and its capabilities (no Qt).

A plugin's entry point (:mod:`sorter_gui.plugins`) names a :class:`CameraBackend` or
:class:`ArmBackend`, or just a factory ``create(section, context) -> device`` (a backend with
no special capabilities). The simulated table is a capability like the others: a backend that
has one gives a :data:`TableFactory`, and the devices reach it through :class:`SimulatedTable`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence, Sized
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from sorter_gui import plugins
from sorter_gui.config import AppConfig, ArmConfig, CameraConfig
from sorter_gui.domain.arm import Pose
from sorter_gui.hardware.arm import Arm
from sorter_gui.hardware.camera import Camera

Point3 = tuple[float, float, float]


@runtime_checkable
class SimulatedTable(Protocol):
    """A table that exists only in software: the camera renders it, the arm picks from it, and
    it knows what lies on it (the job's summary and the resumed job read it)."""

    @property
    def parts(self) -> Sized: ...

    tool_marker_visible: bool  # calibration: a marker under the tool, for the camera to see

    def check_parts(self, names: Iterable[str], where: str) -> tuple[str, ...]: ...

    def set_catalogue(
        self,
        part_names: Sequence[str],
        bins: Mapping[str, Point3],
        part_bins: Mapping[str, str] | None = None,
    ) -> None: ...

    def reset(self, seed: int, parts: int, **scene_options: Any) -> Any: ...

    def persist_to(self, path: str | Path | None) -> None: ...

    def load_state_file(self, path: str | Path) -> None: ...


@runtime_checkable
class KnowsTruth(Protocol):
    """A simulated table that can say what truly lies where (an optional capability of a
    :class:`SimulatedTable`): catalogue parts, sorted / in a wrong bin, strangers binned, each
    bin's contents and every thing left with the reason (``sorter-job --json``'s
    ``sim_truth``)."""

    def sim_truth(self) -> dict[str, Any]: ...


@runtime_checkable
class DrawsToolMarker(Protocol):
    """A camera that draws the table's tool marker, this many pixels across."""

    def tool_marker_radius_px(self) -> float: ...


@runtime_checkable
class PrintedFiducials(Protocol):
    """A table with fiducials printed on it, at known table positions (mm), this big (the radius
    of their black quadrants, mm): where the config names none, the job checks the camera
    against these."""

    fiducials_mm: tuple[tuple[float, float], ...]
    fiducial_radius_mm: float


@runtime_checkable
class KnowsOwnMapping(Protocol):
    """A camera whose pixel-to-table mapping is known without calibrating (a simulated one)."""

    def mapping(self) -> Any: ...


@dataclass(frozen=True)
class TableLayout:
    """The cell's parts and their bins, for the simulated table."""

    part_names: tuple[str, ...]
    bins: Mapping[str, Point3]
    part_bins: Mapping[str, str]
    where: str  # where the part names come from, for messages ("parts")


TableFactory = Callable[[AppConfig, TableLayout], SimulatedTable]


@dataclass(frozen=True)
class BackendContext:
    """What the cell hands a backend's factory besides its own config section."""

    app: AppConfig | None = None  # the whole config (None: a device on its own, sorter-camera)
    table: SimulatedTable | None = None
    on_pose: Callable[[Pose], None] | None = None  # live poses, for arms with ``live_poses``
    loop: bool = True  # a camera that plays files: start over at the end
    basler_settings: Any = None  # sorter-camera's settings, over the config's


def _no_ports() -> list[str]:
    return []


@dataclass(frozen=True)
class CameraBackend:
    create: Callable[[CameraConfig, BackendContext], Camera]
    settle_s: float = 0.3  # how long until a frame shows what just moved
    table: TableFactory | None = None  # it renders a simulated table
    # refuses (CatalogueError) parts it cannot show; None: it shows whatever lies in view
    check_parts: Callable[[Iterable[str], str], tuple[str, ...]] | None = None


@dataclass(frozen=True)
class ArmBackend:
    create: Callable[[ArmConfig, BackendContext], Arm]
    table: TableFactory | None = None  # it picks from a simulated table
    default_bins: Mapping[str, Point3] | None = None  # bins where the config names none
    live_poses: bool = False  # reports its pose while it moves (BackendContext.on_pose)
    reconnects: bool = False  # can be rebuilt on another port (the arm panel's port chooser)
    list_ports: Callable[[], list[str]] = field(default=_no_ports)


def camera_backend(name: str) -> CameraBackend:
    """The installed camera backend ``name`` (:class:`plugins.UnknownBackendError` if none)."""
    found = plugins.load(plugins.CAMERA, name)
    return found if isinstance(found, CameraBackend) else CameraBackend(create=found)


def arm_backend(name: str) -> ArmBackend:
    """The installed arm backend ``name`` (:class:`plugins.UnknownBackendError` if none)."""
    found = plugins.load(plugins.ARM, name)
    return found if isinstance(found, ArmBackend) else ArmBackend(create=found)
