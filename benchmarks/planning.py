"""Planner benchmark: the paper's Fig. 10 protocol, three instance families, a Fig. 8-like plot.

Run: ``.venv/bin/python benchmarks/planning.py`` (``--quick`` for a short smoke run). OR-Tools
(the ``bench`` extra) supplies the best known plan where Held-Karp cannot; without it the best
of the planner's own methods stands in and the table says so.

1. Fig. 10 protocol: 21 instances of growing size, 10 runs each of the plain and the NN-seeded
   GA, the extreme run counts dropped, mean generations until the final best was first reached.
2. Families ``bins`` / ``slots`` / ``scatter`` at n = 12, 50, 200: each method's optimisable
   travel (everything except the fixed pick->drop legs) as excess over the best known plan
   and over the assignment lower bound, and the median wall time per plan.
3. ``docs/planning_convergence.png``: best and mean distance per generation, GA vs NN-seeded GA.
"""

from __future__ import annotations

import argparse
import io
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sorter_gui.fileio import atomic_write_bytes
from sorter_gui.planning import plan
from sorter_gui.planning.construct import nearest_neighbour, patched_assignment
from sorter_gui.planning.exact import held_karp
from sorter_gui.planning.ga import converged_at
from sorter_gui.planning.instances import LAYOUTS, generate_instance
from sorter_gui.planning.local_search import improve_order
from sorter_gui.planning.planner import polish_kicks
from sorter_gui.planning.problem import CostModel

ROOT = Path(__file__).resolve().parents[1]
PLOT = ROOT / "docs" / "planning_convergence.png"
FIG10_SIZES = tuple(range(5, 46, 2))  # 21 instances of growing size
FIG10_RUNS = 10
METHODS = ("nn", "ga", "ga-nn", "best")


# --- 1. the paper's Fig. 10 protocol ----------------------------------------------------


def trimmed_mean(values: list[float]) -> float:
    ordered = sorted(values)
    return float(np.mean(ordered[1:-1] if len(ordered) > 2 else ordered))


def fig10(sizes: tuple[int, ...], runs: int, layout: str) -> list[dict]:
    rows = []
    for n in sizes:
        problem = generate_instance(n, seed=1000 + n, layout=layout)
        row: dict = {"n": n}
        for method in ("ga", "ga-nn"):
            gens, lengths = [], []
            for run in range(runs):
                result = plan(problem, method, seed=run)
                gens.append(converged_at(result.history))
                lengths.append(result.length)
            row[method] = trimmed_mean(gens)
            row[method + " length"] = float(np.mean(lengths))
        rows.append(row)
    return rows


def print_fig10(rows: list[dict], layout: str, runs: int) -> dict[str, float]:
    print(f"\n### Fig. 10 protocol ({layout} layout, {runs} runs per instance, extremes dropped)\n")
    print("| n | GA gens | NN-GA gens | saved | GA mean length (mm) | NN-GA mean length (mm) |")
    print("|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['n']} | {r['ga']:.1f} | {r['ga-nn']:.1f} | {r['ga'] - r['ga-nn']:+.1f} | "
            f"{r['ga length']:.1f} | {r['ga-nn length']:.1f} |"
        )
    saved = [r["ga"] - r["ga-nn"] for r in rows]
    summary = {
        "mean_saved": float(np.mean(saved)),
        "over_15": sum(s > 15 for s in saved),
        "fewer": sum(s > 0 for s in saved),
        "shorter": sum(r["ga-nn length"] < r["ga length"] for r in rows),
    }
    print(
        f"\nNN-seeded GA converged on average {summary['mean_saved']:.1f} generations sooner "
        f"(fewer on {summary['fewer']}/{len(rows)} instances, more than 15 fewer on "
        f"{summary['over_15']}); its final plan was shorter on {summary['shorter']}/{len(rows)}. "
        "Paper: about 3 fewer on average, more than 15 for many targets."
    )
    return summary


# --- 2. families ------------------------------------------------------------------------


def ortools_plan(costs: CostModel, seconds: float) -> np.ndarray | None:
    try:
        from ortools.constraint_solver import pywrapcp, routing_enums_pb2
    except ImportError:
        return None
    n = costs.n
    matrix = np.rint(costs.depot * 1000).astype(np.int64)  # micrometres, integers for OR-Tools
    manager = pywrapcp.RoutingIndexManager(n + 1, 1, 0)
    routing = pywrapcp.RoutingModel(manager)
    transit = routing.RegisterTransitMatrix(matrix.tolist())
    routing.SetArcCostEvaluatorOfAllVehicles(transit)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    )
    params.time_limit.FromMilliseconds(int(seconds * 1000))
    solution = routing.SolveWithParameters(params)
    if solution is None:
        return None
    order = []
    index = solution.Value(routing.NextVar(routing.Start(0)))
    while not routing.IsEnd(index):
        order.append(manager.IndexToNode(index) - 1)
        index = solution.Value(routing.NextVar(index))
    return np.array(order, dtype=np.intp)


@dataclass
class Cell:
    excess_best: list[float]
    excess_bound: list[float]
    seconds: list[float]


def families(sizes: dict[int, tuple[int, float]]) -> tuple[dict, str]:
    """``sizes``: n -> (instances, OR-Tools seconds). Returns ({(layout, n, method): Cell}, ref)."""
    cells: dict[tuple[str, int, str], Cell] = {}
    references: set[str] = set()
    for layout in LAYOUTS:
        for n, (count, ort_seconds) in sizes.items():
            for k in range(count):
                problem = generate_instance(n, seed=k + 1, layout=layout)
                costs = CostModel.of(problem)
                results = {}
                for method in METHODS + (("exact",) if n <= 12 else ()):
                    started = time.perf_counter()
                    result = plan(problem, method, seed=k)
                    results[method] = (result.length, time.perf_counter() - started)
                    bound = result.lower_bound
                for label, construct in (
                    ("nn+ls", nearest_neighbour),
                    ("patch+ls", patched_assignment),
                ):
                    # ablation: one seed of the default mode, polished, without the GA around it
                    started = time.perf_counter()
                    _, length = improve_order(
                        costs, construct(costs), np.random.default_rng(k), polish_kicks(n)
                    )
                    results[label] = (length, time.perf_counter() - started)
                if n <= 12:
                    best_known = costs.length(held_karp(costs))
                else:
                    started = time.perf_counter()
                    order = ortools_plan(costs, ort_seconds)
                    if order is None:
                        references.add("this planner's methods (OR-Tools not installed)")
                    else:
                        references.add(
                            f"OR-Tools guided local search for {ort_seconds:g} s at n={n}"
                        )
                        results["ortools"] = (costs.length(order), time.perf_counter() - started)
                    best_known = min(length for length, _ in results.values())
                travel_best = best_known - costs.fixed
                travel_bound = bound - costs.fixed
                for method, (length, seconds) in results.items():
                    cell = cells.setdefault((layout, n, method), Cell([], [], []))
                    cell.excess_best.append((length - best_known) / travel_best)
                    cell.excess_bound.append((length - bound) / travel_bound)
                    cell.seconds.append(seconds)
    return cells, ", ".join(sorted(references)) or "-"


def print_families(cells: dict, sizes: dict[int, tuple[int, float]]) -> list[str]:
    print("\n### Instance families: optimisable travel above the best known plan and the bound\n")
    print(
        "| family | n | method | excess over best known, mean / max | "
        "excess over lower bound, mean | median time per plan |"
    )
    print("|---|---:|---|---:|---:|---:|")
    failures = []
    for layout in LAYOUTS:
        for n in sizes:
            for method in (*METHODS, "nn+ls", "patch+ls", "exact", "ortools"):
                cell = cells.get((layout, n, method))
                if cell is None:
                    continue
                median = statistics.median(cell.seconds)
                print(
                    f"| {layout} | {n} | {method} | {_pct(np.mean(cell.excess_best))} / "
                    f"{_pct(max(cell.excess_best))} | {_pct(np.mean(cell.excess_bound))} "
                    f"| {_ms(median)} |"
                )
                if method == "best":
                    failures += _check_targets(layout, n, cell, median)
    return failures


def _pct(fraction: float) -> str:
    # a plan that meets the bound can sit a rounding error below it
    return f"{100 * fraction:.2f}%" if abs(fraction) >= 5e-7 else "0.00%"


def _ms(seconds: float) -> str:
    return f"{seconds * 1000:.0f} ms" if seconds >= 0.01 else f"{seconds * 1000:.1f} ms"


def _check_targets(layout: str, n: int, cell: Cell, median: float) -> list[str]:
    worst = max(cell.excess_best)
    problems = []
    if n <= 12 and worst > 1e-9:
        problems.append(f"{layout} n={n}: not the exact optimum (worst {100 * worst:.3f}%)")
    if n == 50 and (worst > 0.01 or median > 0.1):
        problems.append(f"{layout} n=50: worst {100 * worst:.2f}% (<= 1%), {_ms(median)} (<= 100)")
    if n == 200 and (worst > 0.03 or median > 1.0):
        problems.append(f"{layout} n=200: worst {100 * worst:.2f}% (<= 3%), {_ms(median)} (<= 1 s)")
    return problems


# --- 3. the Fig. 8-like plot ------------------------------------------------------------


def convergence_plot(path: Path, n: int = 40, layout: str = "bins", seed: int = 7) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    problem = generate_instance(n, seed=seed, layout=layout)
    fig, (ax_best, ax_mean) = plt.subplots(1, 2, figsize=(10, 4.2), dpi=110)
    for method, label, colour in (
        ("ga", "plain GA", "tab:red"),
        ("ga-nn", "NN-seeded GA (paper)", "tab:blue"),
    ):
        result = plan(problem, method, seed=0, generations=300, patience=300)
        gens = [h.generation for h in result.history]
        ax_best.plot(gens, [h.best for h in result.history], color=colour, label=label)
        ax_mean.plot(gens, [h.mean for h in result.history], color=colour, lw=0.8, label=label)
    best = plan(problem, "best", seed=0)
    ax_best.axhline(
        best.length, color="tab:green", lw=1.2, ls="--", label=f"default mode ({best.length:.0f})"
    )
    ax_best.axhline(best.lower_bound, color="k", lw=0.8, ls=":", label="assignment lower bound")
    ax_best.set_title("best of the population (cf. the paper's Fig. 8)")
    ax_mean.set_title("population mean")
    for ax in (ax_best, ax_mean):
        ax.set_xlabel("generation")
        ax.set_ylabel("total path length (mm)")
        ax.legend(fontsize=8)
    fig.suptitle(f"{n} parts, {layout} layout, population 60, seed 0")
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    atomic_write_bytes(path, buffer.getvalue())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a short smoke run")
    parser.add_argument("--ortools-seconds", type=float, default=4.0, help="per n=50 instance")
    parser.add_argument("--ortools-seconds-200", type=float, default=10.0)
    parser.add_argument("--fig10-layout", choices=LAYOUTS, default="bins")
    parser.add_argument("--no-plot", action="store_true")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    if args.quick:
        fig_sizes, runs = FIG10_SIZES[::5], 4
        sizes = {12: (2, 0.0), 50: (2, 1.0)}
    else:
        fig_sizes, runs = FIG10_SIZES, FIG10_RUNS
        sizes = {12: (5, 0.0), 50: (5, args.ortools_seconds), 200: (3, args.ortools_seconds_200)}

    print("## Planner benchmark\n")
    print(f"numpy {np.__version__}, Python {sys.version.split()[0]}")
    print_fig10(fig10(fig_sizes, runs, args.fig10_layout), args.fig10_layout, runs)
    cells, reference = families(sizes)
    failures = print_families(cells, sizes)
    print(
        f"\nBest known: the exact optimum (Held-Karp) for n <= 12; otherwise the best of "
        f"{reference} and every method above."
    )
    counts = ", ".join(f"n={n}: {c}" for n, (c, _) in sizes.items())
    print(f"Instances per family: {counts}.")
    if failures:
        print("\nTargets MISSED for the default mode: " + "; ".join(failures))
    else:
        print(
            "\nAll targets met by the default mode (exact for n <= 12, <= 1% at 50, <= 3% at "
            "200, <= 100 ms at 50, <= 1 s at 200)."
        )
    if not args.no_plot:
        convergence_plot(PLOT)
        print(f"\nConvergence plot: {PLOT.relative_to(ROOT)}")
    print(f"\nBenchmark wall time {time.perf_counter() - started:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
