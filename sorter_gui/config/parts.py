"""The parts sections: ``[parts.<name>]`` (colour, bin, the classical detector's rule) and the
bins they name."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import Discriminator, Field, Tag, field_validator, model_validator

from sorter_gui.config.loading import StrictModel, field_error
from sorter_gui.domain.catalogue import COLOUR_EXPECTED, CatalogueError, parse_colour
from sorter_gui.domain.part_rules import HUE_MAX, PartRule


class BinConfig(StrictModel):
    x_mm: float
    y_mm: float
    z_mm: float = -20.0  # the drop height

    @property
    def point(self) -> tuple[float, float, float]:
        return (self.x_mm, self.y_mm, self.z_mm)


def _bin_kind(value: Any) -> str | None:
    if isinstance(value, str):
        return "{name}"
    if isinstance(value, dict | BinConfig):
        return "{table}"
    return None


#: A bin given in place (``{x_mm, y_mm, z_mm}``) or by the name of a ``[bins]`` table.
BinRef = Annotated[
    Annotated[str, Tag("{name}"), Field(min_length=1)] | Annotated[BinConfig, Tag("{table}")],
    Discriminator(
        _bin_kind,
        custom_error_type="bin",
        custom_error_message="expected a table {x_mm, y_mm[, z_mm]} or the name of a [bins] table",
    ),
]


class ClassicRuleConfig(StrictModel):
    """``[parts.<name>.classic]``: how the classical detector tells this part (every condition
    given must hold; none: the part of every region no other part's rule claims). Widths in
    pixels of a 1280-pixel-wide image; ``hue``: OpenCV hue 0..179 of the bright, saturated body
    pixels (``[170, 10]`` wraps through red)."""

    hue: (
        tuple[Annotated[int, Field(ge=0, le=HUE_MAX)], Annotated[int, Field(ge=0, le=HUE_MAX)]]
        | None
    ) = None
    min_hue_fraction: float = Field(0.4, gt=0, le=1)
    min_width_px: float | None = Field(None, gt=0, le=2000)
    max_width_px: float | None = Field(None, gt=0, le=2000)

    @model_validator(mode="after")
    def _widths(self) -> ClassicRuleConfig:
        low, high = self.min_width_px, self.max_width_px
        if low is not None and high is not None and low >= high:
            raise field_error(("max_width_px",), f"must be above min_width_px ({low:g})", high)
        return self

    def rule(self, name: str) -> PartRule:
        return PartRule(name, self.hue, self.min_hue_fraction, self.min_width_px, self.max_width_px)


class PartConfig(StrictModel):
    """``[parts.<name>]``: one part the cell sorts."""

    colour: str | list[int] | None = Field(
        None, description="display colour: '#rrggbb' or [r, g, b] (unset: a default)"
    )
    bin: BinRef | None = Field(
        None,
        description="where the part is dropped: {x_mm, y_mm[, z_mm]}, or the name of a [bins] "
        "table (parts may share one); unset: the [bins] table of the part's own name",
    )
    classic: ClassicRuleConfig | None = Field(
        None, description="the classical detector's rule (the paper's parts have defaults)"
    )

    @field_validator("colour", mode="before")
    @classmethod
    def _colour(cls, value: Any) -> Any:
        if value is None:
            return None
        try:
            parse_colour(value)
        except CatalogueError:
            raise ValueError(COLOUR_EXPECTED) from None
        return value if isinstance(value, str) else list(value)

    @property
    def rgb(self) -> tuple[int, int, int] | None:
        return None if self.colour is None else parse_colour(self.colour)


REJECT_BIN = "reject"  # the name of a reject bin given in place
