"""Where the Teach workspace reads and writes its parts.

:class:`CellConfigCatalogue` (the workspace's source): the cell's own parts, as its config's
``[parts]`` has them (or as the cell resolved them from its model and bins), followed by the
parts taught but not deployed yet, which live in the teach project's ``catalogue.toml``. Saving
writes the whole catalogue to ``catalogue.toml`` and, for the parts the cell sorts, their colour
and bin into the cell's config file as ``[parts.<name>]`` (through ``sorter_gui.user_config``,
comments kept); the running cell takes them at once. A new part joins the cell's ``[parts]``
when a model that knows it is deployed (``teach.deploy``); a part the cell sorts stays in its
``[parts]`` until then even when it is renamed or removed here (its model knows it by name).

:class:`ProjectCatalogue` is the project file alone (a workspace without a cell config).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from sorter_gui.config import AppConfig, ConfigError
from sorter_gui.domain.catalogue import CatalogueError
from sorter_gui.teach.catalogue import BinMM, TeachCatalogue, TeachPart
from sorter_gui.teach.deploy import DeployError, with_parts
from sorter_gui.user_config import save_config

log = logging.getLogger(__name__)


class CatalogueSource(Protocol):
    def load(self) -> TeachCatalogue: ...

    def save(self, catalogue: TeachCatalogue) -> None: ...

    def describe(self) -> str: ...


class ProjectCatalogue:
    """``PROJECT/catalogue.toml``; a missing file starts as ``seed`` (written on first save)."""

    def __init__(self, path: Path, seed: TeachCatalogue) -> None:
        self.path = path
        self._seed = seed

    def load(self) -> TeachCatalogue:
        if not self.path.is_file():
            return self._seed
        return TeachCatalogue.load(self.path)

    def save(self, catalogue: TeachCatalogue) -> None:
        catalogue.save(self.path)
        log.info("catalogue saved to %s (%d parts)", self.path, len(catalogue))

    def describe(self) -> str:
        return str(self.path)


@dataclass(frozen=True)
class CellSide:
    """The running cell as the catalogue sees it: its parts (colours and bins, in its class
    order), its config, the file its settings are saved to and the file that config came from
    (the first save's starting point)."""

    parts: TeachCatalogue
    config: AppConfig
    path: Path | None
    template: Path | None = None


class CellConfigCatalogue:
    """The cell config's ``[parts]`` plus the project's parts not deployed yet (see the module
    docstring). ``cell()`` describes the running cell now; ``apply(config)`` makes it run a
    saved config."""

    def __init__(
        self,
        project_file: Path,
        cell: Callable[[], CellSide],
        apply: Callable[[AppConfig], object],
    ) -> None:
        self.path = project_file
        self._cell = cell
        self._apply = apply

    def load(self) -> TeachCatalogue:
        side = self._cell()
        parts = list(side.parts)
        if self.path.is_file():
            taught = TeachCatalogue.load(self.path)
            parts += [p for p in taught if p.name not in side.parts]
        return TeachCatalogue(tuple(parts))

    def save(self, catalogue: TeachCatalogue) -> None:
        side = self._cell()
        new = self._cell_config(side, catalogue)  # refused (CatalogueError) before any write
        catalogue.save(self.path)
        log.info("catalogue saved to %s (%d parts)", self.path, len(catalogue))
        if new is None:
            return
        if side.path is not None:
            try:
                save_config(side.path, new, side.config, template=side.template)
            except (ConfigError, OSError) as exc:
                raise CatalogueError(f"the cell's config cannot be saved: {exc}") from None
            log.info("the cell's parts saved to %s", side.path)
        try:
            self._apply(new)
        except ConfigError as exc:
            log.error("the cell's parts were saved but the running cell cannot use them: %s", exc)

    def _cell_config(self, side: CellSide, catalogue: TeachCatalogue) -> AppConfig | None:
        """The cell's config with the colours and bins edited here, or None when nothing the
        cell uses changed."""
        merged = []
        for mine in side.parts:
            edited = catalogue.part(mine.name) if mine.name in catalogue else mine
            merged.append(TeachPart(mine.name, edited.rgb, edited.bin_mm or mine.bin_mm))
        if tuple(merged) == side.parts.parts:
            return None
        try:
            return with_parts(side.config, side.parts.names, TeachCatalogue(tuple(merged)))
        except DeployError as exc:
            raise CatalogueError(f"the cell cannot take this: {exc}") from None

    def describe(self) -> str:
        return f"{self.path} and the cell's [parts]"


def catalogue_source(
    project_file: Path,
    cell: Callable[[], CellSide] | Mapping[str, BinMM],
    apply: Callable[[AppConfig], object] | None = None,
) -> CatalogueSource:
    """The catalogue the workspace edits: the cell's ``[parts]`` and the project's taught parts
    (``cell`` a function describing the running cell, ``apply`` making it run a saved config);
    with ``cell`` a mapping of part names to bins, the project file alone, seeded from it."""
    if callable(cell):
        return CellConfigCatalogue(project_file, cell, apply or (lambda _config: None))
    return ProjectCatalogue(project_file, TeachCatalogue.of(list(cell), dict(cell)))
