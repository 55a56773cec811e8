"""``sorter-eval``: score COCO results (with ``direction``) against a dataset.

sorter-eval --data data/test --predictions pred.json [--json metrics.json]
    [--model model.pt | --score-threshold T]

Beside mAP it reports recall and precision at an operating point, the share of images with every
part found and the share with no false detection: the threshold of ``--score-threshold``, else the
operating point ``--model`` records, else 0.5. Score predictions made at a low threshold (e.g.
``sorter-detect --score-threshold 0.05``) so mAP sees the whole curve.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from sorter_gui import cli_common
from sorter_gui.cli_common import probability
from sorter_gui.fileio import atomic_write_json
from sorter_gui.vision.dataset import CocoDataset, DatasetError
from sorter_gui.vision.evaluate import evaluate_report, format_report
from sorter_gui.vision.operating_point import DEFAULT_THRESHOLD
from sorter_gui.vision.results import PredictionsError, load_results

PROG = "sorter-eval"


def build_parser() -> argparse.ArgumentParser:
    parser = cli_common.make_parser(
        PROG,
        "Score COCO results (with a direction per result) against a dataset.",
        epilog="example:\n  sorter-eval --data data/test --predictions pred.json "
        "[--json metrics.json] [--model model.pt | --score-threshold 0.4]",
    )
    parser.add_argument("--data", type=Path, required=True, help="dataset folder")
    parser.add_argument("--predictions", type=Path, required=True, help="COCO results JSON")
    parser.add_argument("--json", type=Path, default=None, help="write the metrics here")
    parser.add_argument(
        "--model",
        type=Path,
        default=None,
        help="DiffDDet checkpoint whose operating point (score threshold) to report at",
    )
    parser.add_argument(
        "--score-threshold",
        type=probability,
        default=None,
        help=f"report recall and precision at this score (default: --model's operating point, "
        f"else {DEFAULT_THRESHOLD})",
    )
    return parser


def report_threshold(args: argparse.Namespace) -> tuple[float, str]:
    """The threshold to report at, and where it comes from."""
    if args.score_threshold is not None:
        return args.score_threshold, "--score-threshold"
    if args.model is not None:
        # deferred: torch loads only when a model is named
        from sorter_gui.vision.diffddet.checkpoint import operating_point_of, read_checkpoint

        point = operating_point_of(read_checkpoint(args.model), args.model)
        if point is not None:
            return point.threshold, f"the operating point of {args.model}: {point.describe()}"
        return DEFAULT_THRESHOLD, f"the default ({args.model} records no operating point)"
    return DEFAULT_THRESHOLD, "the default (no --model or --score-threshold given)"


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        cli_common.start_logging(args, PROG)
        if args.json is not None:
            cli_common.output_file(args.json, "--json")
    except cli_common.UsageError as exc:
        return cli_common.fail(PROG, exc)
    try:
        dataset = CocoDataset.load(args.data, check_files=False)
        results = load_results(
            args.predictions,
            image_ids=[e.id for e in dataset.images],
            categories=len(dataset.categories),
        )
        threshold, source = report_threshold(args)
        report = evaluate_report(dataset, results, score_threshold=threshold)
        if args.json is not None:
            atomic_write_json(args.json, report.metrics)
    except (DatasetError, PredictionsError, OSError, ValueError) as exc:
        print(f"sorter-eval: error: {str(exc).replace(chr(10), '; ')}", file=sys.stderr)
        return 2
    print(format_report(report))
    print(f"score threshold {threshold:.3f}: {source}")
    if args.json is not None:
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
