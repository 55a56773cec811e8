"""Why the hostile benchmark's jobs left what they left: reads ``benchmarks/hostile.py --json``
and prints, per job and in all, each part the sim still has beside what the job listed at that
place (nearest entry within ``--radius`` mm), and every failed grasp by the sim's reason.

    .venv/bin/python benchmarks/hostile_diagnose.py OUT.json [--radius 5] [--parts]
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import re
import sys
from pathlib import Path
from typing import Any

#: a miss in the sim's events -> the kind of failure
MISS_KINDS = (
    ("covered", re.compile(r"is covered by")),
    ("jaw landed", re.compile(r"a jaw landed on")),
    ("off centre", re.compile(r"mm from its centre")),
    ("nothing under", re.compile(r"nothing under the jaws")),
    ("too wide", re.compile(r"wider than the open jaws")),
    ("above", re.compile(r"above the parts")),
)


def miss_kind(event: str) -> str | None:
    for kind, pattern in MISS_KINDS:
        if pattern.search(event):
            return kind
    return None


def compare(run: dict[str, Any], radius: float) -> list[tuple[str, str, str, str]]:
    """(sim id, part, the sim's reason, the job's reason or "-") per thing the sim has left."""
    where = {p["id"]: p for p in run.get("table", [])}
    listed = run.get("left_listed", [])
    out = []
    for entry in run["truth"]["left"]:
        place = where.get(entry["id"])
        job = "-"
        if place is not None and listed:
            near = min(
                listed,
                key=lambda e: math.dist((e["x_mm"], e["y_mm"]), (place["x_mm"], place["y_mm"])),
            )
            if math.dist((near["x_mm"], near["y_mm"]), (place["x_mm"], place["y_mm"])) <= radius:
                job = near["reason"]
        out.append((entry["id"], entry["part"], entry["reason"], job))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("json", type=Path)
    ap.add_argument("--radius", type=float, default=5.0)
    ap.add_argument("--parts", action="store_true", help="list every part left")
    args = ap.parse_args(argv)
    results = json.loads(args.json.read_text())
    for detector, runs in results.items():
        pairs: collections.Counter[tuple[str, str]] = collections.Counter()
        misses: collections.Counter[str] = collections.Counter()
        for run in runs:
            rows = compare(run, args.radius)
            kinds = collections.Counter(miss_kind(e) for e in run["events"])
            kinds.pop(None, None)
            misses.update(kinds)
            pairs.update((sim, job) for _id, _part, sim, job in rows)
            t = run["truth"]
            print(
                f"{detector} seed {run['seed']}: sorted {t['sorted']}/{t['catalogue_parts']}, "
                f"{run['state']} ({run['reason']}); misses {dict(kinds)}"
            )
            if args.parts:
                for pid, part, sim, job in rows:
                    print(f"    {pid} {part}: sim {sim!r}, job {job!r}")
        print(f"{detector}: (sim's reason, job's reason) for every thing left:")
        for (sim, job), n in pairs.most_common():
            print(f"    {n:3d}  sim {sim!r:16} job {job!r}")
        print(f"{detector}: failed grasps by the sim's reason: {dict(misses.most_common())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
