"""The backends installed: cameras, arms, detectors (and dataset renderers), by name.

Every backend, the simulated ones included, is an entry point of a group below, declared by the
package that provides it (``[project.entry-points."sorter_gui.cameras"]`` in its
pyproject.toml). The name is what the config's ``camera.backend``, ``arm.backend`` or
``detector.kind`` says; the entry point is loaded only when that backend is used, so torch or
pypylon are imported only by the cells that need them. See docs/plugins.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from importlib.metadata import EntryPoint, entry_points
from typing import Any

CAMERAS = "sorter_gui.cameras"
ARMS = "sorter_gui.arms"
DETECTORS = "sorter_gui.detectors"
DATASET_RENDERERS = "sorter_gui.dataset_renderers"


class UnknownBackendError(LookupError):
    """A name no installed package provides in that group."""


@dataclass(frozen=True)
class Group:
    """Which entry point group a config key names a member of."""

    name: str
    key: str  # the config key, for messages: "camera.backend"


CAMERA = Group(CAMERAS, "camera.backend")
ARM = Group(ARMS, "arm.backend")
DETECTOR = Group(DETECTORS, "detector.kind")
DATASET_RENDERER = Group(DATASET_RENDERERS, "renderer")


def _entry_points(group: str) -> dict[str, EntryPoint]:
    return {ep.name: ep for ep in entry_points(group=group)}


def installed(group: Group) -> tuple[str, ...]:
    """The names installed in ``group``, sorted."""
    return tuple(sorted(_entry_points(group.name)))


def not_installed(group: Group, name: str) -> str | None:
    """Why ``name`` cannot be used (naming the installed ones), or None when it is installed."""
    if name in _entry_points(group.name):
        return None
    names = ", ".join(installed(group)) or "none"
    return (
        f"no backend {name!r} is installed (installed: {names}; a plugin declares one as an "
        f"entry point in the group {group.name!r})"
    )


def check_installed(group: Group, name: str) -> str:
    """``name`` when a package provides it, else :class:`UnknownBackendError` naming the key,
    the name and the installed names."""
    why = not_installed(group, name)
    if why is not None:
        raise UnknownBackendError(f"{group.key}: {why}")
    return name


def load(group: Group, name: str) -> Any:
    """The object the entry point ``name`` of ``group`` names (imported now, once)."""
    check_installed(group, name)
    return _load(group.name, name)


@cache
def _load(group: str, name: str) -> Any:
    return _entry_points(group)[name].load()
