"""Scene files: a simulated table as JSON, so a table (a field failure, a hard case) can be
replayed: ``python -m sorter_gui.sim table --save-scene FILE`` writes one, ``sorter-job --sim
--scene FILE`` (``[sim] scene``) sorts it.

``{"format": "sorter_gui.simscene", "version": 1, "seed": N, "names": [catalogue...],
"parts": [part...], "on": [[upper id, lower id]...], "look": {TableLook keys} or null}``; a
part is ``SimScene``'s (``id, category, x_mm, y_mm, angle_deg, length_mm, width_mm,
height_mm, style_seed, kind``), strangers among them. A bad file is a :class:`SceneFileError`
naming the file and the key.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

from sorter_gui.domain.catalogue import CatalogueError
from sorter_gui.fileio import atomic_write_json, read_text
from sorter_gui.sim.hostile import TableLook
from sorter_gui.sim.looks import check_renderable
from sorter_gui.sim.scene import SimScene, part_from_dict

SCENE_FORMAT = "sorter_gui.simscene"
SCENE_VERSION = 1


class SceneFileError(ValueError):
    """A scene file that cannot be read, naming the file and the key."""


def scene_to_dict(scene: SimScene) -> dict[str, Any]:
    look = scene.look
    return {
        "format": SCENE_FORMAT,
        "version": SCENE_VERSION,
        "seed": scene.seed,
        "names": list(scene.names),
        "parts": [asdict(p) for p in scene.parts],
        "on": [list(pair) for pair in scene.on],
        "look": None if look is None else look.to_dict(),
    }


def write_scene_file(path: str | Path, scene: SimScene) -> None:
    atomic_write_json(Path(path), scene_to_dict(scene), indent=1)


def scene_from_dict(data: Any, source: str) -> SimScene:
    """The scene in ``data`` (``SceneFileError`` naming ``source`` and the key)."""
    expected = f"expected a {SCENE_FORMAT} version {SCENE_VERSION} object"
    if not isinstance(data, dict) or data.get("format") != SCENE_FORMAT:
        raise SceneFileError(f"{source}: not a simulated scene; {expected}")
    if data.get("version") != SCENE_VERSION:
        raise SceneFileError(f"{source}: version {data.get('version')!r}; {expected}")
    missing = [k for k in ("seed", "names", "parts") if k not in data]
    if missing:
        raise SceneFileError(f"{source}: key {missing[0]!r} is missing; {expected}")
    try:
        names = check_renderable([str(n) for n in data["names"]], f"{source}: names")
    except (CatalogueError, TypeError) as exc:
        raise SceneFileError(f"{source}: names: {exc}") from None
    if not isinstance(data["parts"], list):
        raise SceneFileError(f"{source}: parts: expected a list of parts")
    parts = []
    for i, item in enumerate(data["parts"]):
        try:
            parts.append(part_from_dict(item))
        except (KeyError, TypeError, ValueError) as exc:
            raise SceneFileError(f"{source}: parts[{i}]: {exc}") from None
    ids = [p.id for p in parts]
    if len(ids) != len(set(ids)):
        raise SceneFileError(f"{source}: parts: two parts share an id")
    on = []
    for i, pair in enumerate(data.get("on") or []):
        if not (isinstance(pair, list) and len(pair) == 2 and all(p in ids for p in pair)):
            raise SceneFileError(
                f"{source}: on[{i}]: got {pair!r}; expected [upper id, lower id] of two parts"
            )
        on.append((str(pair[0]), str(pair[1])))
    look = data.get("look")
    try:
        table_look = None if look is None else TableLook.from_dict(look, f"{source}: look")
    except ValueError as exc:
        raise SceneFileError(str(exc)) from None
    try:
        seed = int(data["seed"])
    except (TypeError, ValueError):
        raise SceneFileError(f"{source}: seed: got {data['seed']!r}; expected an integer") from None
    return SimScene(seed, tuple(parts), names, tuple(on), table_look)


def read_scene_file(path: str | Path) -> SimScene:
    p = Path(path)
    text = read_text(p, "simulated scene", SceneFileError)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise SceneFileError(f"{p}: not JSON ({exc})") from None
    return scene_from_dict(data, str(p))
