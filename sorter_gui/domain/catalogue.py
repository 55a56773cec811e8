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

import re
from collections import Counter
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


#: The rule every part name keeps (the cell config, a catalogue, a model, a teach project).
PART_NAME_RULE = (
    "a part name must be non-blank, without surrounding spaces, line breaks or tabs, and "
    "differ from the other names by more than case"
)


def is_part_name(name: object) -> bool:
    """Whether ``name`` can name a part on its own (see :data:`PART_NAME_RULE`)."""
    return (
        isinstance(name, str)
        and bool(name.strip())
        and name == name.strip()
        and not any(ch in name for ch in "\n\r\t")
    )


def part_name_key(name: str) -> str:
    """What two names of one part share: "Nut" and "nut" in one cell are a mistake."""
    return name.casefold()


def check_part_name(name: object, where: str = "part name") -> str:
    """``name``, or :class:`CatalogueError` naming ``where`` when it breaks the rule."""
    if not is_part_name(name):
        raise CatalogueError(f"{where}: {PART_NAME_RULE} (got {name!r})")
    return name  # type: ignore[return-value]


def repeated_part_names(names: Iterable[str]) -> list[str]:
    """The names another name repeats, ignoring case, sorted."""
    found = list(names)
    keys = Counter(part_name_key(n) for n in found)
    return sorted({n for n in found if keys[part_name_key(n)] > 1})


def check_part_names(
    names: Iterable[str], where: str = "catalogue", *, allow_empty: bool = False
) -> tuple[str, ...]:
    """The names as a tuple, or :class:`CatalogueError`: at least one part (unless
    ``allow_empty``), each keeping :data:`PART_NAME_RULE`, none twice (ignoring case)."""
    found = tuple(names) if not isinstance(names, str) else (names,)
    if not found and not allow_empty:
        raise CatalogueError(f"{where}: no parts (expected 1 or more part names)")
    bad = [n for n in found if not is_part_name(n)]
    if bad:
        raise CatalogueError(f"{where}: {PART_NAME_RULE} (got {', '.join(repr(b) for b in bad)})")
    repeated = repeated_part_names(found)
    if repeated:
        raise CatalogueError(
            f"{where}: part name(s) {', '.join(repeated)} listed twice "
            "(part names must differ by more than case)"
        )
    return found


#: What a colour value may be, as messages say it.
COLOUR_EXPECTED = "expected a colour '#rrggbb' or [r, g, b] (each 0..255)"
_HEX_COLOUR = re.compile(r"^#[0-9a-fA-F]{6}$")


def parse_colour(value: object, where: str = "colour") -> RGB:
    """(r, g, b) of ``'#rrggbb'`` or ``[r, g, b]`` (integers 0..255); else
    :class:`CatalogueError` naming ``where``."""
    if isinstance(value, str) and _HEX_COLOUR.match(value):
        return (int(value[1:3], 16), int(value[3:5], 16), int(value[5:7], 16))
    if (
        isinstance(value, list | tuple)
        and len(value) == 3
        and all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 255 for v in value)
    ):
        r, g, b = value
        return (r, g, b)
    raise CatalogueError(f"{where}: {COLOUR_EXPECTED} (got {value!r})")


def rgb_to_hex(rgb: RGB) -> str:
    """``'#rrggbb'`` of (r, g, b)."""
    return "#{:02x}{:02x}{:02x}".format(*rgb)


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
    "COLOUR_EXPECTED",
    "FALLBACK_RGB",
    "PALETTE_RGB",
    "PAPER_CATALOGUE",
    "PAPER_PARTS",
    "PART_NAME_RULE",
    "RGB",
    "Catalogue",
    "CatalogueError",
    "PartSpec",
    "check_catalogue",
    "check_part_name",
    "check_part_names",
    "describe",
    "is_part_name",
    "parse_colour",
    "part_name_key",
    "repeated_part_names",
    "rgb_to_hex",
]
