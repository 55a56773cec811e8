"""Recipes: named cell configs (``NAME.toml``) in the ``[opcua] recipes`` folder, chosen by the
line (SelectRecipe)."""

from __future__ import annotations

import re
from pathlib import Path

from sorter_gui.cell.remote import Refused
from sorter_gui.config import AppConfig, ConfigError, load_app_config

NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
# what a recipe may not change on a running cell (the devices are open)
FIXED = ("camera", "arm", "sim", "calibration")


def recipe_names(folder: Path | None) -> tuple[str, ...]:
    if folder is None or not folder.is_dir():
        return ()
    return tuple(sorted(p.stem for p in folder.glob("*.toml") if NAME.fullmatch(p.stem)))


def load_recipe(folder: Path | None, name: str, current: AppConfig) -> AppConfig:
    """The recipe ``name``'s config, checked against the running cell; :class:`Refused` with
    the reason when there is none, it is not valid, or it changes a device."""
    if folder is None:
        raise Refused("SelectRecipe: no recipes folder is configured (opcua.recipes)")
    if not NAME.fullmatch(name):
        raise Refused(
            f"SelectRecipe: {name!r} is not a recipe name (letters, digits, _ . -; "
            f"recipes: {', '.join(recipe_names(folder)) or 'none'})"
        )
    path = folder / f"{name}.toml"
    if not path.is_file():
        raise Refused(
            f"SelectRecipe: no recipe {name!r} in {folder} "
            f"(recipes: {', '.join(recipe_names(folder)) or 'none'})"
        )
    try:
        config = load_app_config(path)
    except ConfigError as exc:
        raise Refused(f"SelectRecipe: {exc}") from None
    changed = [key for key in FIXED if getattr(config, key) != getattr(current, key)]
    if changed:
        raise Refused(
            f"SelectRecipe: recipe {name!r} changes {', '.join(changed)}, which needs a "
            "restart of the cell; a recipe may change the parts, bins, detector, planner "
            "and job settings"
        )
    return config.model_copy(update={"opcua": current.opcua})
