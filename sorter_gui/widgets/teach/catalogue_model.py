"""The workspace's one copy of the catalogue: every edit is saved at once and announced, and a
rename or removal reaches the label files too."""

from __future__ import annotations

import logging

from PySide6.QtCore import QObject, Signal
from PySide6.QtGui import QColor

from sorter_gui.domain.catalogue import RGB, CatalogueError
from sorter_gui.teach.captures import CaptureFolder
from sorter_gui.teach.catalogue import BinMM, TeachCatalogue
from sorter_gui.teach.catalogue_source import CatalogueSource
from sorter_gui.teach.labels import LabelStore

log = logging.getLogger(__name__)


class CatalogueModel(QObject):
    changed = Signal(object)  # TeachCatalogue
    refused = Signal(str)

    def __init__(self, source: CatalogueSource, folder: CaptureFolder, store: LabelStore) -> None:
        super().__init__()
        self.source = source
        self.folder = folder
        self.store = store
        self.load_error: str | None = None
        try:
            self.catalogue = source.load()
        except CatalogueError as exc:  # shown on the page; saving starts a new file
            log.error("%s", exc)
            self.catalogue = TeachCatalogue()
            self.load_error = str(exc)

    @property
    def names(self) -> list[str]:
        return list(self.catalogue.names)

    def colors(self) -> dict[str, QColor]:
        return {p.name: QColor(*p.rgb) for p in self.catalogue}

    def _images(self) -> list[str]:
        return [f.image for f in self.folder.frames()]

    def _set(self, catalogue: TeachCatalogue) -> None:
        self.source.save(catalogue)
        self.catalogue = catalogue
        self.changed.emit(catalogue)

    def edit(self, what: str, *args: object) -> bool:
        """``added``/``renamed``/``removed``/``with_colour``/``with_bin`` with its arguments;
        False (and ``refused``) when the catalogue refuses it."""
        try:
            new = getattr(self.catalogue, what)(*args)
        except CatalogueError as exc:
            self.refused.emit(str(exc))
            return False
        if what == "renamed" and args[0] != args[1]:
            n = self.store.rename_part(str(args[0]), str(args[1]), self._images())
            log.info("renamed %s to %s in %d label(s)", args[0], args[1], n)
        elif what == "removed":
            n = self.store.remove_part(str(args[0]), self._images())
            log.info("removed %s and its %d label(s)", args[0], n)
        self._set(new)
        return True

    def add(self, name: str, rgb: RGB | None = None) -> bool:
        return self.edit("added", name, rgb)

    def rename(self, old: str, new: str) -> bool:
        return self.edit("renamed", old, new)

    def remove(self, name: str) -> bool:
        return self.edit("removed", name)

    def set_colour(self, name: str, rgb: RGB) -> bool:
        return self.edit("with_colour", name, rgb)

    def set_bin(self, name: str, bin_mm: BinMM | None) -> bool:
        return self.edit("with_bin", name, bin_mm)

    def labels_using(self, name: str) -> int:
        return self.store.count_part(name, self._images())
