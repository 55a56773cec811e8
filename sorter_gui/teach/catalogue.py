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

import re
import tomllib
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import tomli_w

from sorter_gui.domain.catalogue import CATEGORY_RGB
from sorter_gui.fileio import atomic_write_text

RGB = tuple[int, int, int]
BinMM = tuple[float, float, float]

#: Colours handed to new parts that bring none (after the paper's parts' own colours).
PALETTE_RGB: tuple[RGB, ...] = (
    (60, 220, 90),
    (255, 70, 70),
    (80, 120, 255),
    (170, 110, 255),
    (255, 170, 200),
    (140, 255, 210),
    (205, 160, 90),
    (0, 160, 150),
    (255, 255, 255),
    (150, 150, 150),
)
_HEX = re.compile(r"^#[0-9a-fA-F]{6}$")


class CatalogueError(ValueError):
    """An edit or a file the catalogue refuses; the message names the part or the key."""


def rgb_to_hex(rgb: RGB) -> str:
    return "#{:02x}{:02x}{:02x}".format(*rgb)


def hex_to_rgb(text: str, where: str = "colour") -> RGB:
    if not isinstance(text, str) or not _HEX.match(text):
        raise CatalogueError(f"{where}: expected a colour '#rrggbb' (got {text!r})")
    return (int(text[1:3], 16), int(text[3:5], 16), int(text[5:7], 16))


def check_name(name: Any, where: str = "part name") -> str:
    if not isinstance(name, str) or not name.strip():
        raise CatalogueError(f"{where}: expected a non-blank name (got {name!r})")
    if name != name.strip():
        raise CatalogueError(f"{where}: {name!r} starts or ends with a space")
    if any(ch in name for ch in "\n\r\t"):
        raise CatalogueError(f"{where}: {name!r} holds a line break or tab")
    return name


@dataclass(frozen=True)
class TeachPart:
    name: str
    rgb: RGB
    bin_mm: BinMM | None = None


@dataclass(frozen=True)
class TeachCatalogue:
    parts: tuple[TeachPart, ...] = ()

    def __post_init__(self) -> None:
        names = [check_name(p.name) for p in self.parts]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise CatalogueError(f"part name(s) {', '.join(repeated)} listed twice")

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
        check_name(name)
        if name in self:
            raise CatalogueError(f"part {name!r} is already in the catalogue")
        return TeachCatalogue((*self.parts, TeachPart(name, rgb or self.next_colour(), bin_mm)))

    def renamed(self, old: str, new: str) -> TeachCatalogue:
        self.part(old)
        check_name(new)
        if new != old and new in self:
            raise CatalogueError(f"cannot rename {old!r} to {new!r}: that part already exists")
        return TeachCatalogue(tuple(replace(p, name=new) if p.name == old else p for p in self))

    def removed(self, name: str) -> TeachCatalogue:
        self.part(name)
        return TeachCatalogue(tuple(p for p in self.parts if p.name != name))

    def with_colour(self, name: str, rgb: RGB) -> TeachCatalogue:
        self.part(name)
        if len(rgb) != 3 or not all(0 <= int(v) <= 255 for v in rgb):
            raise CatalogueError(f"part {name!r}: colour must be three values 0..255 (got {rgb})")
        value = tuple(int(v) for v in rgb)
        return TeachCatalogue(tuple(replace(p, rgb=value) if p.name == name else p for p in self))  # type: ignore[arg-type]

    def with_bin(self, name: str, bin_mm: BinMM | None) -> TeachCatalogue:
        self.part(name)
        value = None if bin_mm is None else _check_bin(bin_mm, f"part {name!r}: bin")
        return TeachCatalogue(
            tuple(replace(p, bin_mm=value) if p.name == name else p for p in self)
        )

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
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise CatalogueError(f"{path}: catalogue file not found") from None
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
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
            name = check_name(entry.get("name"), f"{where}.name")
            rgb = hex_to_rgb(entry.get("colour", ""), f"{where}.colour")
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
