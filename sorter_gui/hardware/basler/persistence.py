"""pylon's own feature files (.pfs): one camera model's complete node values.

App-level settings (:mod:`.settings`) are the portable form; a .pfs is for "exactly this
camera, exactly as configured in pylon Viewer". Loading always validates: without that
pylon writes out-of-range values silently.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pypylon import genicam, pylon

from sorter_gui.fileio import atomic_write_bytes
from sorter_gui.hardware.camera import CameraError


def save_pfs(nodemap: Any, path: str | Path) -> Path:
    """Write ``nodemap`` to ``path`` atomically (pylon writes a scratch file; we rename it in)."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    scratch = target.with_name(f".{target.name}.pylon.tmp")
    try:
        pylon.FeaturePersistence.Save(str(scratch), nodemap)
        return atomic_write_bytes(target, scratch.read_bytes())
    except genicam.GenericException as exc:
        raise CameraError(f"{target}: cannot save camera features: {str(exc).strip()}") from None
    finally:
        scratch.unlink(missing_ok=True)


def load_pfs(nodemap: Any, path: str | Path, camera: str) -> None:
    """Load a .pfs into ``nodemap`` with validation; grabbing must be stopped.

    ``camera`` names the camera (serial and model) in the error for a file from another model.
    """
    source = Path(path)
    if not source.is_file():
        raise CameraError(f"{source}: .pfs file not found")
    try:
        pylon.FeaturePersistence.Load(str(source), nodemap, True)
    except genicam.GenericException as exc:
        raise CameraError(
            f"{source}: not loadable on camera {camera}: {str(exc).strip()}"
        ) from None
