"""The pick-order problem, its cost (the paper's eq. 10 generalised) and its JSON form.

An order visits every item once: from ``start`` to the first pick, from each pick to its drop
(a fixed leg, whatever the order), from each drop to the next pick, and from the last drop to
``end`` when there is one. Distances are planar Euclidean, in millimetres.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from numbers import Real
from typing import Any

import numpy as np

Point = tuple[float, float]


class InstanceError(ValueError):
    """A malformed planning instance; the message names the offending field."""


def _point(value: Any, where: str) -> Point:
    values = None
    if not isinstance(value, (str, bytes, Mapping)):
        try:
            values = list(value)
        except TypeError:
            values = None
    if values is None or len(values) != 2:
        raise InstanceError(f"{where}: expected [x, y] (two numbers in mm), got {value!r}")
    out = []
    for v in values:
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, Real) or not math.isfinite(v):
            raise InstanceError(f"{where}: expected [x, y] (two finite numbers), got {value!r}")
        out.append(float(v))
    return (out[0], out[1])


@dataclass(frozen=True)
class PlanItem:
    """One part to move: picked at ``pick`` and dropped at ``drop`` (table mm)."""

    id: str
    pick: Point
    drop: Point

    def __post_init__(self) -> None:
        if not isinstance(self.id, str) or not self.id:
            raise InstanceError(f"item id: expected a non-empty string, got {self.id!r}")
        object.__setattr__(self, "pick", _point(self.pick, f"item {self.id!r} pick"))
        object.__setattr__(self, "drop", _point(self.drop, f"item {self.id!r} drop"))


@dataclass(frozen=True)
class PlanProblem:
    """Where the arm starts, the items to move, and where it must end (None: anywhere)."""

    start: Point
    items: tuple[PlanItem, ...]
    end: Point | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", _point(self.start, "start"))
        if self.end is not None:
            object.__setattr__(self, "end", _point(self.end, "end"))
        items = tuple(self.items)
        for k, item in enumerate(items):
            if not isinstance(item, PlanItem):
                raise InstanceError(f"items[{k}]: expected a PlanItem, got {type(item).__name__}")
        seen: set[str] = set()
        for item in items:
            if item.id in seen:
                raise InstanceError(f"items: duplicate id {item.id!r}")
            seen.add(item.id)
        object.__setattr__(self, "items", items)

    @property
    def size(self) -> int:
        return len(self.items)

    def ids(self, order: Sequence[int]) -> tuple[str, ...]:
        return tuple(self.items[i].id for i in order)


@dataclass(frozen=True, eq=False)
class CostModel:
    """The problem as arrays.

    ``start[j]`` = d(start, pick_j); ``link[i, j]`` = d(drop_i, pick_j); ``end[i]`` =
    d(drop_i, end) or 0; ``service[i]`` = d(pick_i, drop_i), whose sum ``fixed`` no order changes.
    ``depot`` is the same as an asymmetric TSP on n + 1 nodes, node 0 standing for start/end.
    """

    start: np.ndarray
    link: np.ndarray
    end: np.ndarray
    service: np.ndarray
    fixed: float
    depot: np.ndarray

    @property
    def n(self) -> int:
        return int(self.start.shape[0])

    @classmethod
    def of(cls, problem: PlanProblem) -> CostModel:
        n = problem.size
        picks = np.array([it.pick for it in problem.items], dtype=float).reshape(n, 2)
        drops = np.array([it.drop for it in problem.items], dtype=float).reshape(n, 2)
        start = np.hypot(*(picks - np.asarray(problem.start)).T) if n else np.zeros(0)
        link = np.hypot(
            drops[:, None, 0] - picks[None, :, 0], drops[:, None, 1] - picks[None, :, 1]
        )
        if problem.end is None:
            end = np.zeros(n)
        else:
            end = np.hypot(*(drops - np.asarray(problem.end)).T) if n else np.zeros(0)
        service = np.hypot(*(drops - picks).T) if n else np.zeros(0)
        depot = np.zeros((n + 1, n + 1))
        depot[0, 1:] = start
        depot[1:, 0] = end
        depot[1:, 1:] = link
        return cls(start, link, end, service, float(service.sum()), depot)

    def length(self, order: Sequence[int] | np.ndarray) -> float:
        """Total travel of one order (indices into the items)."""
        o = np.asarray(order, dtype=np.intp)
        if o.size == 0:
            return 0.0
        return float(self.start[o[0]] + self.link[o[:-1], o[1:]].sum() + self.end[o[-1]]) + (
            self.fixed
        )

    def lengths(self, population: np.ndarray) -> np.ndarray:
        """Total travel of every row of a (P, n) array of orders, at once."""
        pop = np.asarray(population, dtype=np.intp)
        return (
            self.start[pop[:, 0]]
            + self.link[pop[:, :-1], pop[:, 1:]].sum(axis=1)
            + self.end[pop[:, -1]]
            + self.fixed
        )


def order_length(problem: PlanProblem, order: Sequence[int]) -> float:
    """Length of ``order`` computed leg by leg, straight from the definition (a reference)."""
    if sorted(order) != list(range(problem.size)):
        raise InstanceError(f"order: expected a permutation of 0..{problem.size - 1}")
    total = 0.0
    here = problem.start
    for i in order:
        item = problem.items[i]
        total += math.dist(here, item.pick) + math.dist(item.pick, item.drop)
        here = item.drop
    if problem.end is not None and order:
        total += math.dist(here, problem.end)
    return total


# --- JSON form --------------------------------------------------------------------------


def problem_from_dict(data: Any) -> PlanProblem:
    """Build a problem from ``{"start": [x, y], "end": [x, y] | null, "items": [...]}``."""
    if not isinstance(data, Mapping):
        raise InstanceError(f"instance: expected a JSON object, got {type(data).__name__}")
    unknown = set(data) - {"start", "end", "items"}
    if unknown:
        raise InstanceError(f"instance: unknown key(s) {sorted(unknown)}")
    if "start" not in data:
        raise InstanceError("instance: missing key 'start' ([x, y] in mm)")
    if "items" not in data:
        raise InstanceError("instance: missing key 'items' (a list of {id, pick, drop})")
    start = _point(data["start"], "start")
    end_raw = data.get("end")
    end = None if end_raw is None else _point(end_raw, "end")
    raw_items = data["items"]
    if not isinstance(raw_items, list):
        raise InstanceError(f"items: expected a list, got {type(raw_items).__name__}")
    if not raw_items:
        raise InstanceError("items: expected at least one item, got an empty list")
    items = []
    for k, raw in enumerate(raw_items):
        where = f"items[{k}]"
        if not isinstance(raw, Mapping):
            raise InstanceError(f"{where}: expected an object with id, pick, drop")
        for key in ("id", "pick", "drop"):
            if key not in raw:
                raise InstanceError(f"{where}: missing key {key!r}")
        extra = set(raw) - {"id", "pick", "drop", "category"}
        if extra:
            raise InstanceError(f"{where}: unknown key(s) {sorted(extra)}")
        ident = raw["id"]
        if isinstance(ident, bool) or not isinstance(ident, (str, int)):
            raise InstanceError(f"{where}.id: expected a string or integer, got {ident!r}")
        pick = _point(raw["pick"], f"{where}.pick")
        drop = _point(raw["drop"], f"{where}.drop")
        items.append(PlanItem(str(ident), pick, drop))
    return PlanProblem(start=start, items=tuple(items), end=end)


def problem_to_dict(problem: PlanProblem) -> dict[str, Any]:
    return {
        "start": list(problem.start),
        "end": None if problem.end is None else list(problem.end),
        "items": [
            {"id": it.id, "pick": list(it.pick), "drop": list(it.drop)} for it in problem.items
        ],
    }
