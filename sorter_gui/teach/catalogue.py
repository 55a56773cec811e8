"""The teach project's parts: name, display colour and bin, in class order.

Until the cell config carries the product-wide catalogue (``[parts.<name>]``), the Teach
workspace keeps its parts here, in ``PROJECT/catalogue.toml``::

    [[parts]]
    name = "drcode"
    colour = "#00c8ff"
    bin = [180.0, -200.0, -20.0]   # x, y, z in arm millimetres; absent: no bin yet

A :class:`TeachCatalogue` is immutable: every edit returns a new one, so an edit that is
refused leaves the old one as it was.
"""

from __future__ import annotations

import tomllib
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import tomli_w

from sorter_gui.domain.catalogue import (
    CATEGORY_RGB,
    PALETTE_RGB,
    RGB,
    CatalogueError,
    check_part_name,
    check_part_names,
    parse_colour,
    part_name_key,
    rgb_to_hex,
)
from sorter_gui.fileio import atomic_write_text, read_text

BinMM = tuple[float, float, float]


@dataclass(frozen=True)
class TeachPart:
    name: str
    rgb: RGB
    bin_mm: BinMM | None = None


@dataclass(frozen=True)
class TeachCatalogue:
    parts: tuple[TeachPart, ...] = ()

    def __post_init__(self) -> None:
        check_part_names(self.names, "teach catalogue", allow_empty=True)

    # --- reading ----------------------------------------------------------------------
    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parts)

    def __len__(self) -> int:
        return len(self.parts)

    def __iter__(self) -> Iterator[TeachPart]:
        return iter(self.parts)

    def __contains__(self, name: object) -> bool:
        return name in self.names

    def part(self, name: str) -> TeachPart:
        for p in self.parts:
            if p.name == name:
                return p
        raise CatalogueError(f"no part {name!r} in the catalogue [{', '.join(self.names)}]")

    def rgb(self, name: str) -> RGB | None:
        return next((p.rgb for p in self.parts if p.name == name), None)

    def without_bin(self, names: Iterable[str] | None = None) -> list[str]:
        """The parts (of ``names``, default all) that have no bin."""
        wanted = self.names if names is None else tuple(names)
        return [n for n in wanted if n not in self or self.part(n).bin_mm is None]

    # --- editing (each returns a new catalogue) -------------------------------------
    def added(
        self, name: str, rgb: RGB | None = None, bin_mm: BinMM | None = None
    ) -> TeachCatalogue:
        check_part_name(name)
        if self._same_part(name) is not None:
            raise CatalogueError(
                f"part {name!r} is already in the catalogue (as {self._same_part(name)!r}; part "
                "names must differ by more than case)"
            )
        return TeachCatalogue((*self.parts, TeachPart(name, rgb or self.next_colour(), bin_mm)))

    def renamed(self, old: str, new: str) -> TeachCatalogue:
        self.part(old)
        check_part_name(new)
        if self._same_part(new) not in (None, old):
            raise CatalogueError(f"cannot rename {old!r} to {new!r}: that part already exists")
        return TeachCatalogue(tuple(replace(p, name=new) if p.name == old else p for p in self))

    def removed(self, name: str) -> TeachCatalogue:
        self.part(name)
        return TeachCatalogue(tuple(p for p in self.parts if p.name != name))

    def with_colour(self, name: str, rgb: RGB) -> TeachCatalogue:
        self.part(name)
        value = parse_colour(tuple(rgb), f"part {name!r}: colour")
        return TeachCatalogue(tuple(replace(p, rgb=value) if p.name == name else p for p in self))

    def with_bin(self, name: str, bin_mm: BinMM | None) -> TeachCatalogue:
        self.part(name)
        value = None if bin_mm is None else _check_bin(bin_mm, f"part {name!r}: bin")
        return TeachCatalogue(
            tuple(replace(p, bin_mm=value) if p.name == name else p for p in self)
        )

    def _same_part(self, name: str) -> str | None:
        """The part's name that ``name`` names too (ignoring case), if any."""
        key = part_name_key(name)
        return next((p.name for p in self.parts if part_name_key(p.name) == key), None)

    def next_colour(self) -> RGB:
        taken = {p.rgb for p in self.parts}
        return next((c for c in PALETTE_RGB if c not in taken), PALETTE_RGB[len(self) % 10])

    # --- files --------------------------------------------------------------------------
    @classmethod
    def of(cls, names: Iterable[str], bins: Mapping[str, BinMM] | None = None) -> TeachCatalogue:
        """Parts with the shared colour table's colours (else the palette's) and ``bins``."""
        cat = cls()
        for name in names:
            cat = cat.added(name, CATEGORY_RGB.get(name), (bins or {}).get(name))
        return cat

    def to_toml(self) -> str:
        parts = []
        for p in self.parts:
            entry: dict[str, Any] = {"name": p.name, "colour": rgb_to_hex(p.rgb)}
            if p.bin_mm is not None:
                entry["bin"] = [round(float(v), 3) for v in p.bin_mm]
            parts.append(entry)
        head = "# The teach project's parts, in class order (edited in Teach > Catalogue).\n"
        return head + tomli_w.dumps({"parts": parts})

    def save(self, path: Path) -> Path:
        return atomic_write_text(path, self.to_toml())

    @classmethod
    def load(cls, path: Path) -> TeachCatalogue:
        text = read_text(path, "catalogue file", CatalogueError)
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise CatalogueError(f"{path}: cannot be read as TOML: {exc}") from None
        raw = data.get("parts", [])
        if not isinstance(raw, list):
            raise CatalogueError(f"{path}: key 'parts': expected a list of [[parts]] tables")
        parts = []
        for i, entry in enumerate(raw):
            where = f"{path}: parts[{i}]"
            if not isinstance(entry, dict):
                raise CatalogueError(f"{where}: expected a table")
            unknown = sorted(set(entry) - {"name", "colour", "bin"})
            if unknown:
                raise CatalogueError(f"{where}: unknown key(s) {', '.join(unknown)}")
            name = check_part_name(entry.get("name"), f"{where}.name")
            rgb = parse_colour(entry.get("colour", ""), f"{where}.colour")
            bin_mm = entry.get("bin")
            parts.append(
                TeachPart(name, rgb, None if bin_mm is None else _check_bin(bin_mm, f"{where}.bin"))
            )
        try:
            return cls(tuple(parts))
        except CatalogueError as exc:
            raise CatalogueError(f"{path}: {exc}") from None


def _check_bin(value: Any, where: str) -> BinMM:
    ok = isinstance(value, list | tuple) and len(value) in (2, 3)
    if ok:
        ok = all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    if not ok:
        raise CatalogueError(f"{where}: expected [x, y, z] in millimetres (got {value!r})")
    x, y, *z = (float(v) for v in value)
    return (x, y, z[0] if z else -20.0)
