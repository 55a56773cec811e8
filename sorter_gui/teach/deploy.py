"""Making a taught model the cell's detector, and rolling back to the one before.

Deploying copies the model into ``PROJECT/models/`` (so deleting a run never breaks the cell),
writes ``detector.model`` and the model's parts as the cell's ``[parts]`` (colour and bin from
the teach catalogue; a part's classical rule and a shared ``[bins]`` table whose place did not
change are kept) into the cell's config file (through ``sorter_gui.user_config``, which keeps
the file's comments), and records what it replaced in ``PROJECT/deployments.json``; rolling
back writes that back.

A model is refused when one of its parts has no bin (the cell would not know where to drop it),
when a bin is out of the arm's reach, when the simulated cell cannot draw one of its parts, or
when its recorded validation is below the config's ``detector.min_map50`` (the cell would fall
back to the classical detector).
"""

from __future__ import annotations

import datetime as dt
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sorter_gui.config import AppConfig, BinConfig, ConfigError, PartConfig, parse_model
from sorter_gui.domain.catalogue import CatalogueError, rgb_to_hex
from sorter_gui.fileio import atomic_write_bytes, atomic_write_json, read_text_if_exists
from sorter_gui.hardware.backend import camera_backend
from sorter_gui.teach.catalogue import TeachCatalogue
from sorter_gui.user_config import save_config


class DeployError(ValueError):
    """A model the cell must not take; the message says why and what to do."""


@dataclass(frozen=True)
class DeployTarget:
    """The cell's config as it runs and the file its settings are saved to."""

    config: AppConfig
    path: Path | None
    template: Path | None = None


def check_deployable(
    parts: Sequence[str],
    catalogue: TeachCatalogue,
    recorded_map50: float | None,
    config: AppConfig,
) -> None:
    missing = catalogue.without_bin(parts)
    if missing:
        raise DeployError(
            f"the model's part(s) {', '.join(missing)} have no bin: set one in Teach > Catalogue"
            " (type it, click it in the live view, or take the arm's pose)"
        )
    for name in parts:
        x, y, z = catalogue.part(name).bin_mm  # type: ignore[misc]
        why = config.arm.bin_problem(x, y, z)
        if why:
            raise DeployError(f"the bin of {name!r} is out of the arm's reach: {why[1]}")
    check_drawable = camera_backend(config.camera.backend).check_parts
    if check_drawable is not None:
        try:
            check_drawable(parts, "the model's parts")
        except CatalogueError as exc:
            raise DeployError(f"{exc} (the cell's camera is simulated)") from None
    floor = config.detector.min_map50
    if floor is not None and (recorded_map50 is None or recorded_map50 < floor):
        shown = "none" if recorded_map50 is None else f"{recorded_map50:.3f}"
        raise DeployError(
            f"the model records validation mAP50 {shown}, below detector.min_map50 {floor:g}:"
            " the cell would use the classical detector instead (train longer, label more,"
            " or lower detector.min_map50 in Settings)"
        )


def deployed_config(
    config: AppConfig, model: Path, parts: Sequence[str], catalogue: TeachCatalogue
) -> AppConfig:
    """The config with ``model`` as its detector and ``parts`` as its ``[parts]``, validated
    (:class:`DeployError` when the result is not a config the cell takes)."""
    detector = config.detector.model_copy(update={"kind": "diffddet", "model": model})
    return with_parts(config.model_copy(update={"detector": detector}), parts, catalogue)


def with_parts(config: AppConfig, parts: Sequence[str], catalogue: TeachCatalogue) -> AppConfig:
    """The config whose ``[parts]`` are ``parts`` with the teach catalogue's colours and bins
    (a part's classical rule kept; ``[bins]`` tables no part uses any more dropped), validated
    (:class:`DeployError`)."""
    new_parts: dict[str, PartConfig] = {}
    for name in parts:
        taught = catalogue.part(name)
        before = config.parts.get(name)
        new_parts[name] = PartConfig(
            colour=rgb_to_hex(taught.rgb),
            bin=_bin_ref(config, name, taught.bin_mm),  # type: ignore[arg-type]
            classic=None if before is None else before.classic,
        )
    used = {b for n, spec in new_parts.items() if (b := _bin_name(n, spec)) is not None}
    reject = config.job.reject_bin
    if isinstance(reject, str):
        used.add(reject)
    bins = {n: b for n, b in config.bins.items() if n in used}
    return _validated(config.model_copy(update={"parts": new_parts, "bins": bins}))


def _bin_ref(
    config: AppConfig, name: str, bin_mm: tuple[float, float, float]
) -> str | BinConfig | None:
    """How the part's bin is written: as the config had it when it is still there (a shared
    ``[bins]`` table by name, or its own ``[bins.<name>]``), else in place."""
    found = config.bin_of(name)
    spec = config.parts.get(name)
    if found is not None and found[1].point == tuple(float(v) for v in bin_mm):
        if spec is not None and isinstance(spec.bin, str):
            return spec.bin
        if spec is None or spec.bin is None:
            return None  # [bins.<name>]
    x, y, z = bin_mm
    return BinConfig(x_mm=x, y_mm=y, z_mm=z)


def _bin_name(name: str, spec: PartConfig) -> str | None:
    """The ``[bins]`` table a part uses, if any."""
    if isinstance(spec.bin, BinConfig):
        return None
    return spec.bin if isinstance(spec.bin, str) else name


def _validated(config: AppConfig) -> AppConfig:
    try:
        return parse_model(config.model_dump(mode="json"), AppConfig, "the deployed config")
    except ConfigError as exc:
        raise DeployError(str(exc).splitlines()[0]) from None


class DeployHistory:
    def __init__(self, path: Path) -> None:
        self.path = path

    def entries(self) -> list[dict[str, Any]]:
        text = read_text_if_exists(self.path, "deploy history", DeployError)
        if text is None:
            return []
        try:
            data = json.loads(text)
        except ValueError as exc:
            raise DeployError(f"{self.path}: cannot read deploy history: {exc}") from None
        return data if isinstance(data, list) else []

    def write(self, entries: list[dict[str, Any]]) -> None:
        atomic_write_json(self.path, entries)


def _previous(config: AppConfig) -> dict[str, Any]:
    dumped = config.model_dump(mode="json")
    return {
        "kind": config.detector.kind,
        "model": None if config.detector.model is None else str(config.detector.model),
        "bins": {k: [b.x_mm, b.y_mm, b.z_mm] for k, b in config.bins.items()},
        "parts": dumped["parts"],
    }


def deploy(
    best: Path,
    parts: Sequence[str],
    catalogue: TeachCatalogue,
    target: DeployTarget,
    models_dir: Path,
    history: DeployHistory,
    recorded_map50: float | None,
) -> AppConfig:
    """Check, copy, save; returns the config the cell should now run."""
    if target.path is None:
        raise DeployError("the cell has no config file to save to (start it with --config)")
    check_deployable(parts, catalogue, recorded_map50, target.config)
    stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    model = models_dir / f"model-{stamp}-{best.parent.name}.pt"
    atomic_write_bytes(model, best.read_bytes())
    new = deployed_config(target.config, model, parts, catalogue)
    save_config(target.path, new, target.config, template=target.template)
    entries = history.entries()
    entries.append(
        {
            "at": dt.datetime.now().isoformat(timespec="seconds"),
            "model": str(model),
            "source": str(best),
            "parts": list(parts),
            "validation_map50": recorded_map50,
            "previous": _previous(target.config),
        }
    )
    history.write(entries)
    return new


def rollback(target: DeployTarget, history: DeployHistory) -> AppConfig:
    """Put back what the last deployment replaced; returns the config to run."""
    if target.path is None:
        raise DeployError("the cell has no config file to save to (start it with --config)")
    entries = history.entries()
    if not entries:
        raise DeployError("nothing was deployed from this project: nothing to roll back")
    last = entries[-1]
    prev = last["previous"]
    model = None if prev.get("model") is None else Path(prev["model"])
    detector = target.config.detector.model_copy(update={"kind": prev["kind"], "model": model})
    bins = {k: BinConfig(x_mm=v[0], y_mm=v[1], z_mm=v[2]) for k, v in prev["bins"].items()}
    parts = {k: PartConfig.model_validate(v) for k, v in prev.get("parts", {}).items()}
    new = _validated(
        target.config.model_copy(update={"detector": detector, "bins": bins, "parts": parts})
    )
    save_config(target.path, new, target.config, template=target.template)
    history.write(entries[:-1])
    return new
