"""The cell's parts: which parts it sorts, how each is shown and where each is dropped.

Resolved once from the config and the detector (no Qt, no threads):

- the parts are the config's ``[parts]`` (checked against the detector's by
  :func:`sorter_gui.cell.backends.make_detector`), else the detector's own;
- the catalogue is in the detector's class order, so ``Detection.category`` indexes it;
- a part's bin is its ``[parts]`` bin, else ``[bins.<part>]``, else (simulated cell only) the
  simulated table's default bin of that name; every bin is checked against the arm's limits;
- parts share a bin by naming one ``[bins]`` table or by giving equal coordinates (that bin is
  then named after the first of them);
- the reject bin (``job.reject_bin``), where configured.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from sorter_gui.cell.tasks import Point3
from sorter_gui.config import AppConfig, ConfigError
from sorter_gui.domain.catalogue import Catalogue, describe


@dataclass(frozen=True)
class CellCatalogue:
    """The parts in class order with their colours, and the bins."""

    catalogue: Catalogue
    bins: dict[str, Point3]  # part name → drop point
    bin_names: dict[str, str]  # part name → the name of its bin
    reject: Point3 | None = None
    reject_name: str | None = None
    keys: dict[str, str] = field(default_factory=dict)  # part name → the config key of its bin

    @property
    def names(self) -> tuple[str, ...]:
        return self.catalogue.names

    def bin_points(self) -> dict[str, Point3]:
        """{bin name: drop point} of every bin once, the reject bin last."""
        points: dict[str, Point3] = {}
        for part, name in self.bin_names.items():
            points.setdefault(name, self.bins[part])
        if self.reject is not None and self.reject_name is not None:
            points[self.reject_name] = self.reject
        return points

    def parts_in(self, bin_name: str) -> tuple[str, ...]:
        """The parts dropped into the bin of that name."""
        return tuple(p for p, b in self.bin_names.items() if b == bin_name)


def cell_catalogue(
    config: AppConfig,
    detector_parts: Sequence[str],
    sim_bins: Mapping[str, Point3] | None = None,
) -> CellCatalogue:
    """The cell's parts from ``config`` and the detector's parts (``detector.part_names``, in
    class order). ``sim_bins``: the simulated table's default bins by part name, used for parts
    the config gives no bin (the simulated cell only). Raises :class:`ConfigError` naming the
    key: a part without a bin, a bin out of the arm's reach, a ``[bins]`` table no part uses."""
    order = tuple(detector_parts)
    configured = config.part_names
    if configured is not None and set(configured) != set(order):
        # make_detector refuses this first; kept so no caller can build a mismatched cell
        raise ConfigError(
            f"[parts]: the detector knows the parts {describe(order)} but the configuration "
            f"lists {describe(configured)}"
        )
    colours = {n: rgb for n in order if (rgb := _colour(config, n)) is not None}
    catalogue = Catalogue.of(order, colours)
    bins: dict[str, Point3] = {}
    names: dict[str, str] = {}
    keys: dict[str, str] = {}
    by_point: dict[Point3, str] = {}
    for part in order:
        found = config.bin_of(part)
        if found is not None:
            name, b = found
            point = b.point
            key = f"parts.{part}.bin" if _in_place(config, part) else f"bins.{name}"
        elif sim_bins is not None and part in sim_bins:
            point = tuple(float(v) for v in sim_bins[part])  # type: ignore[assignment]
            name, key = part, f"bins.{part}"
        else:
            raise ConfigError(
                f"bins: no bin for {part} (add [parts.{part}] bin = {{x_mm = .., y_mm = ..}}, "
                f"or [bins.{part}] x_mm, y_mm)"
            )
        _check_reach(config, key, point)
        name = by_point.setdefault(point, name) if _in_place(config, part) else name
        by_point.setdefault(point, name)
        bins[part], names[part], keys[part] = point, name, key
    used = set(names.values())
    reject = config.reject()
    if reject is not None:
        used.add(reject[0])
    unknown = [n for n in config.bins if n not in used]
    if unknown:
        raise ConfigError(
            f"bins.{unknown[0]}: no part of the cell uses this bin (its parts: "
            f"{', '.join(order)}); expected a [bins.<part>] table per part"
        )
    if reject is None:
        return CellCatalogue(catalogue, bins, names, keys=keys)
    _check_reach(config, "job.reject_bin", reject[1].point)
    shared = [p for p in order if bins[p] == reject[1].point or names[p] == reject[0]]
    if shared:
        raise ConfigError(
            f"job.reject_bin: is also the bin of part {shared[0]}; expected a bin of its own"
        )
    return CellCatalogue(catalogue, bins, names, reject[1].point, reject[0], keys)


def _colour(config: AppConfig, part: str) -> tuple[int, int, int] | None:
    spec = config.parts.get(part)
    return None if spec is None else spec.rgb


def _in_place(config: AppConfig, part: str) -> bool:
    spec = config.parts.get(part)
    return spec is not None and spec.bin is not None and not isinstance(spec.bin, str)


def _check_reach(config: AppConfig, key: str, point: Point3) -> None:
    problem = config.arm.bin_problem(*point)
    if problem is not None:
        where = key + (f".{problem[0]}" if problem[0] else "")
        raise ConfigError(f"{where}: {problem[1]}")
