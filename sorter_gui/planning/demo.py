"""A console demo of the planner: plain GA vs the paper's NN-seeded GA vs the default mode."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

from sorter_gui.planning.ga import converged_at
from sorter_gui.planning.instances import LAYOUTS, generate_instance
from sorter_gui.planning.planner import PlanResult, plan
from sorter_gui.planning.problem import CostModel, PlanProblem

HISTORY_POINTS = 8


def compact_history(result: PlanResult, points: int = HISTORY_POINTS) -> str:
    """``gen:best`` at a few evenly spaced generations (the first and the last included)."""
    history = result.history
    if not history:
        return "(no GA generations)"
    last = len(history) - 1
    picks = sorted({round(k * last / max(points - 1, 1)) for k in range(points)})
    return "  ".join(f"{history[k].generation}:{history[k].best:.0f}" for k in picks)


def run_demo(problem: PlanProblem, seed: int = 0, out=None) -> dict[str, PlanResult]:
    out = sys.stdout if out is None else out
    fixed = CostModel.of(problem).fixed
    results: dict[str, PlanResult] = {}
    print(
        f"{len(problem.items)} items, start {problem.start}, fixed pick->drop legs {fixed:.1f} mm",
        file=out,
    )
    for method, label in (
        ("ga", "plain GA (paper)"),
        ("ga-nn", "NN-seeded GA (paper's improvement)"),
        ("best", "default: NN-seeded GA + local search"),
    ):
        started = time.perf_counter()
        result = plan(problem, method, seed=seed)
        ms = (time.perf_counter() - started) * 1000
        results[method] = result
        print(f"\n[{method}] {label}: {ms:.0f} ms", file=out)
        print(f"  order        {' '.join(result.order_ids(problem))}", file=out)
        print(
            f"  length       {result.length:.1f} mm (between legs {result.length - fixed:.1f} mm)",
            file=out,
        )
        print(
            f"  lower bound  {result.lower_bound:.1f} mm "
            f"(plan at most {100 * result.gap_bound:.2f}% above the optimum)",
            file=out,
        )
        print(
            f"  generations  {result.generations} (best first reached at generation "
            f"{converged_at(result.history)})",
            file=out,
        )
        print(f"  history      {compact_history(result)}", file=out)
    return results


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="sorter-plan-demo", description=__doc__)
    parser.add_argument("--items", type=int, default=25, help="number of items (default 25)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--layout", choices=LAYOUTS, default="scatter")
    args = parser.parse_args(argv)
    if args.items < 1:
        print("sorter-plan-demo: error: --items: expected at least 1", file=sys.stderr)
        return 2
    run_demo(generate_instance(args.items, args.seed, args.layout), seed=args.seed)
    return 0


if __name__ == "__main__":
    sys.exit(main())
