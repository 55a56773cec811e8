"""sorter_gui: operator application for a vision-guided robotic sorting cell."""

from __future__ import annotations

from sorter_gui.version import version


def __getattr__(name: str) -> str:
    if name == "__version__":  # one version source: the package metadata
        return version()
    raise AttributeError(f"module 'sorter_gui' has no attribute {name!r}")
