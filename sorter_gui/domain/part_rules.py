"""How the classical detector tells parts apart: one rule per part (no OpenCV here, so the
configuration can check rules without loading the detector).

A rule's conditions are on one found region: the hue of its bright, saturated body pixels
(``hue``: an OpenCV hue range 0..179, ``lo > hi`` wraps through red; at least
``min_hue_fraction`` of those pixels inside it) and its width across the long axis
(``min_width_px`` / ``max_width_px``, in pixels of a 1280-pixel-wide image). Every condition a
rule has must hold. Rules are tried most specific first: those with a hue condition (in
catalogue order), then those with width conditions only (the widest ``min_width_px`` first),
then the one rule without conditions, which takes every region no other rule claims. Without
such a fallback rule, a region no rule claims is not reported.

The paper's three parts have default rules (:data:`PAPER_RULES`): an inductor is green or blue,
a drum coil is about twice as wide as a Zener diode, and a Zener diode is the rest.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from sorter_gui.domain.catalogue import CatalogueError, check_part_names

HUE_MAX = 179  # OpenCV's 8-bit hue


@dataclass(frozen=True)
class PartRule:
    """The classical detector's rule for one part (see the module docstring)."""

    name: str
    hue: tuple[int, int] | None = None
    min_hue_fraction: float = 0.4
    min_width_px: float | None = None
    max_width_px: float | None = None

    @property
    def is_fallback(self) -> bool:
        return self.hue is None and self.min_width_px is None and self.max_width_px is None

    def describe(self) -> str:
        found = []
        if self.hue is not None:
            found.append(f"hue {self.hue[0]}..{self.hue[1]} (≥ {self.min_hue_fraction:g})")
        if self.min_width_px is not None:
            found.append(f"width ≥ {self.min_width_px:g} px")
        if self.max_width_px is not None:
            found.append(f"width ≤ {self.max_width_px:g} px")
        return f"{self.name}: " + (", ".join(found) or "every region no other rule claims")


#: The paper's parts, with the values the classical detector was tuned with.
PAPER_RULES: tuple[PartRule, ...] = (
    PartRule("stabilivolt"),
    PartRule("drcode", min_width_px=22.0),
    PartRule("inductance", hue=(35, 130), min_hue_fraction=0.4),
)


def default_rule(name: str) -> PartRule | None:
    """The built-in rule of one of the paper's parts, else None."""
    return next((r for r in PAPER_RULES if r.name == name), None)


def check_rules(rules: Iterable[PartRule], where: str = "classic rules") -> tuple[PartRule, ...]:
    """The rules as a tuple, or :class:`CatalogueError`: names a catalogue accepts, at most
    one fallback rule."""
    found = tuple(rules)
    check_part_names([r.name for r in found], where)
    fallbacks = [r.name for r in found if r.is_fallback]
    if len(fallbacks) > 1:
        raise CatalogueError(
            f"{where}: the parts {', '.join(fallbacks)} all have a rule without conditions "
            "(each would take every region no other rule claims); expected at most one: give "
            "the others a hue or width condition"
        )
    return found


def trial_order(rules: Sequence[PartRule]) -> list[int]:
    """Indices of ``rules`` in the order they are tried."""

    def key(i: int) -> tuple[int, float, int]:
        r = rules[i]
        if r.hue is not None:
            return (0, 0.0, i)
        if not r.is_fallback:
            return (1, -(r.min_width_px or 0.0), i)
        return (2, 0.0, i)

    return sorted(range(len(rules)), key=key)


def hue_inside(hue: Any, low: int, high: int) -> Any:
    """Whether OpenCV hues (a number or a numpy array) lie in [low, high] (``low > high``
    wraps through 179 → 0)."""
    if low <= high:
        return (hue >= low) & (hue <= high)
    return (hue >= low) | (hue <= high)


__all__ = [
    "HUE_MAX",
    "PAPER_RULES",
    "PartRule",
    "check_rules",
    "default_rule",
    "hue_inside",
    "trial_order",
]
