"""The parts catalogue: which parts the cell knows, in class order, and how each is shown.

A :class:`Catalogue` is an ordered tuple of :class:`PartSpec` (a name and a display colour).
``Detection.category`` and a dataset's 0-based category are indices into the catalogue of the
model or dataset they come from; names are what crosses from one to the other. The paper's
three parts (:data:`PAPER_PARTS`) are only the default: of the simulated cell, of a dataset
without a ``categories`` list, and of a checkpoint written before checkpoints carried their
catalogue.

Colours: a part's own colour when given, else :data:`CATEGORY_RGB` for the paper's parts, else
the next unused colour of :data:`PALETTE_RGB`.

    cat = Catalogue.of(["resistor", "led"])
    cat.names, cat.index("led"), cat.rgb(1), cat.label(1, 2)   # ..., 1, (r, g, b), "led2"
    check_catalogue(model_parts, config_parts)   # CatalogueError naming both lists
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass

RGB = tuple[int, int, int]

#: Display colour of each part category, RGB 0..255: the window's overlays, plot and tables
#: and the CLI's overlay images all read this one table.
CATEGORY_RGB: dict[str, RGB] = {
    "stabilivolt": (255, 140, 0),  # orange
    "drcode": (0, 200, 255),  # cyan
    "inductance": (230, 60, 230),  # magenta
}
#: A category the table does not know (a part added to a catalogue without a colour)
FALLBACK_RGB: RGB = (255, 255, 0)

#: The paper's parts, in its class order.
PAPER_PARTS: tuple[str, ...] = ("stabilivolt", "drcode", "inductance")

#: Colours for parts that bring none, in the order they are handed out (distinct from the
#: paper's parts' colours and from the fallback yellow).
PALETTE_RGB: tuple[RGB, ...] = (
    (60, 220, 90),  # green
    (255, 70, 70),  # red
    (80, 120, 255),  # blue
    (170, 110, 255),  # violet
    (255, 170, 200),  # pink
    (140, 255, 210),  # mint
    (205, 160, 90),  # tan
    (0, 160, 150),  # teal
    (255, 255, 255),  # white
    (150, 150, 150),  # grey
)


class CatalogueError(ValueError):
    """A catalogue that cannot be used, or two that disagree; the message names the lists."""


def describe(names: Iterable[str]) -> str:
    """``[a, b, c]``: a list of part names as messages show it."""
    return "[" + ", ".join(names) + "]"


def check_part_names(names: Iterable[str], where: str = "catalogue") -> tuple[str, ...]:
    """The names as a tuple, or :class:`CatalogueError`: at least one part, each a non-blank
    string without surrounding spaces, none twice."""
    found = tuple(names) if not isinstance(names, str) else (names,)
    if not found:
        raise CatalogueError(f"{where}: no parts (expected 1 or more part names)")
    bad = [n for n in found if not isinstance(n, str) or not n.strip() or n != n.strip()]
    if bad:
        raise CatalogueError(
            f"{where}: part names must be non-blank strings without surrounding spaces "
            f"(got {', '.join(repr(b) for b in bad)})"
        )
    repeated = sorted({n for n in found if found.count(n) > 1})
    if repeated:
        raise CatalogueError(f"{where}: part name(s) {', '.join(repeated)} listed twice")
    return found


@dataclass(frozen=True)
class PartSpec:
    """One part of a catalogue: its name and display colour (RGB 0..255)."""

    name: str
    rgb: RGB

    @property
    def bgr(self) -> RGB:
        r, g, b = self.rgb
        return (b, g, r)


@dataclass(frozen=True)
class Catalogue:
    """Parts in class order (index ``i`` is ``Detection.category == i``)."""

    parts: tuple[PartSpec, ...]

    def __post_init__(self) -> None:
        check_part_names([p.name for p in self.parts])

    @classmethod
    def of(cls, names: Iterable[str], colours: Mapping[str, RGB] | None = None) -> Catalogue:
        """A catalogue of ``names``; ``colours`` (RGB by name) override the defaults."""
        ordered = check_part_names(names)
        given = dict(colours or {})
        taken = {tuple(c) for c in given.values()}
        palette = (c for c in PALETTE_RGB if c not in taken)
        parts = []
        for name in ordered:
            if name in given:
                rgb = tuple(int(v) for v in given[name])
            elif name in CATEGORY_RGB:
                rgb = CATEGORY_RGB[name]
            else:
                rgb = next(palette, FALLBACK_RGB)
            parts.append(PartSpec(name, rgb))  # type: ignore[arg-type]
        return cls(tuple(parts))

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parts)

    def __len__(self) -> int:
        return len(self.parts)

    def __iter__(self) -> Iterator[PartSpec]:
        return iter(self.parts)

    def __contains__(self, name: object) -> bool:
        return name in self.names

    def index(self, name: str) -> int:
        """The class index of ``name``; :class:`CatalogueError` for a part it does not hold."""
        try:
            return self.names.index(name)
        except ValueError:
            raise CatalogueError(
                f"part {name!r} is not in the catalogue {describe(self.names)}"
            ) from None

    def name(self, index: int) -> str:
        """The name of class ``index``; :class:`CatalogueError` when out of range."""
        if not 0 <= int(index) < len(self.parts):
            raise CatalogueError(
                f"part index {index} is outside the catalogue {describe(self.names)} "
                f"(expected 0..{len(self.parts) - 1})"
            )
        return self.parts[int(index)].name

    def spec(self, part: int | str) -> PartSpec:
        return self.parts[self.index(part) if isinstance(part, str) else self._checked(part)]

    def rgb(self, part: int | str) -> RGB:
        return self.spec(part).rgb

    def bgr(self, part: int | str) -> RGB:
        return self.spec(part).bgr

    def label(self, category: int, direction: int | None) -> str:
        """The combined label of the paper's Table II, e.g. ``resistor3`` (no digit when the
        direction is unknown)."""
        return f"{self.name(category)}{'' if direction is None else int(direction)}"

    def _checked(self, index: int) -> int:
        self.name(index)
        return int(index)


PAPER_CATALOGUE = Catalogue.of(PAPER_PARTS)


def check_catalogue(
    model_parts: Sequence[str],
    config_parts: Sequence[str],
    *,
    model: str = "the model",
    config: str = "the configuration",
) -> tuple[int, ...]:
    """Refuse a model whose parts are not the configuration's; else, for each of the model's
    class indices, the configuration's index of the same part (names may come in another
    order). The error names both lists."""
    have, want = tuple(model_parts), tuple(config_parts)
    if set(have) != set(want) or len(have) != len(want):
        missing = [n for n in want if n not in have]
        extra = [n for n in have if n not in want]
        detail = []
        if missing:
            detail.append(f"{model} lacks {', '.join(missing)}")
        if extra:
            detail.append(f"{config} lacks {', '.join(extra)}")
        raise CatalogueError(
            f"{model} knows the parts {describe(have)} but {config} lists {describe(want)} ("
            + "; ".join(detail or ["a name repeats"])
            + "); expected the same parts: retrain with `sorter-train --init MODEL` on data of "
            "these parts, or make the configuration's parts the model's"
        )
    return tuple(want.index(n) for n in have)


__all__ = [
    "CATEGORY_RGB",
    "FALLBACK_RGB",
    "PALETTE_RGB",
    "PAPER_CATALOGUE",
    "PAPER_PARTS",
    "RGB",
    "Catalogue",
    "CatalogueError",
    "PartSpec",
    "check_catalogue",
    "check_part_names",
    "describe",
]
