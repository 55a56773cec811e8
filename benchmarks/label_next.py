"""Label less: what labelling the photos the model is least sure of buys over labelling photos at
random, on a real labelled set (a YOLO ``data.yaml``, by default the nuts-bolts table photos).

From a small labelled start (``--start`` photos of the train split, seeded), the shipped model is
fine-tuned once (the "current model" Teach would have); it ranks an unlabelled pool (``--pool``
other train photos, seeded; their labels are not looked at) by
:func:`sorter_gui.vision.uncertainty.score_image`, the measure Teach's "Propose next photos"
uses. The top ``--pick`` photos, and as the baseline ``--pick`` photos of the same pool drawn at
random (seeded), are added to the start; the shipped model is fine-tuned from each set for the
same budget. Every run selects best.pt and its operating point on the valid split only; every
figure is scored on the test split.

The runs go through ``benchmarks/teach_real.py``'s code paths (the importer, ``sorter-train``,
the scoring). Prints a markdown table with the load average (the machine may be shared):

    python benchmarks/label_next.py [DATA_YAML] [--start 5] [--pick 5] [--pool 40]
        [--minutes 4] [--threads 1] [--seed 0] [--work DIR] [--json OUT]
"""

from __future__ import annotations

import argparse
import os
import random
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

# the sibling benchmark (run as a script, its folder is on the path): importer, fine-tune, scoring
import teach_real
import torch

from sorter_gui import shipped
from sorter_gui.fileio import atomic_write_json
from sorter_gui.vision.dataset import ANNOTATIONS_FILE, CocoDataset, ImageEntry
from sorter_gui.vision.diffddet import load_detector
from sorter_gui.vision.uncertainty import Uncertainty, rank, score_image


def seeded_split(
    train: CocoDataset, start: int, pool: int, seed: int
) -> tuple[list[ImageEntry], list[ImageEntry]]:
    """The labelled start and the unlabelled pool: disjoint seeded samples of ``train``."""
    if start + pool > len(train.images):
        raise SystemExit(
            f"--start {start} + --pool {pool}: the train split has only {len(train.images)}"
        )
    drawn = random.Random(seed).sample(sorted(train.images, key=lambda e: e.id), start + pool)
    return drawn[:start], drawn[start:]


def written(train: CocoDataset, entries: list[ImageEntry], folder: Path) -> Path:
    if not (folder / ANNOTATIONS_FILE).is_file():
        train.select(sorted(entries, key=lambda e: e.id)).save(folder)
    return folder


def ranked_pool(
    model: Path, train: CocoDataset, pool: list[ImageEntry]
) -> tuple[list[tuple[ImageEntry, Uncertainty]], float]:
    """The pool, most uncertain first, by ``model`` at its own operating point; and the
    seconds per photo."""
    detector = load_detector(model)
    started = time.perf_counter()
    scored = [(str(e.id), score_image(detector, train.read_image(e))) for e in pool]
    seconds = (time.perf_counter() - started) / max(len(pool), 1)
    by_id = {str(e.id): e for e in pool}
    return [(by_id[r.name], r.uncertainty) for r in rank(scored)], seconds


def parts_in(train: CocoDataset, entries: list[ImageEntry]) -> int:
    ids = {e.id for e in entries}
    return sum(1 for a in train.annotations if a.image_id in ids)


def run_args(args: argparse.Namespace) -> argparse.Namespace:
    """What ``teach_real.fine_tune`` reads."""
    return argparse.Namespace(init=args.init, minutes=args.minutes, seed=args.seed, config=None)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("data_yaml", type=Path, nargs="?", default=teach_real.DEFAULT_DATA)
    ap.add_argument("--start", type=int, default=5, help="labelled photos to start from")
    ap.add_argument("--pick", type=int, default=5, help="photos to label next")
    ap.add_argument("--pool", type=int, default=40, help="unlabelled photos to choose among")
    ap.add_argument("--minutes", type=float, default=4.0, help="budget of each fine-tune")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (the CPU is shared)")
    ap.add_argument("--init", type=Path, default=shipped.model_file(), help="model to fine-tune")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--work", type=Path, default=None, help="imported data and runs (tmp)")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args(argv)
    if not args.data_yaml.is_file():
        print(f"label_next: {args.data_yaml}: no such data.yaml", file=sys.stderr)
        return 2
    if min(args.start, args.pick, args.pool) < 1 or args.pick > args.pool:
        print("label_next: --start, --pick, --pool positive, --pick <= --pool", file=sys.stderr)
        return 2
    torch.set_num_threads(args.threads)
    work = args.work or Path(tempfile.mkdtemp(prefix="sorter-label-next-"))
    sets = teach_real.imported(args.data_yaml, work)
    train, val, test = sets["train"], sets["val"], sets["test"]
    start, pool = seeded_split(train, args.start, args.pool, args.seed)
    tag = f"s{args.start}_p{args.pool}_seed{args.seed}_{args.minutes:g}min"
    runs = work / "runs"
    rtrain = run_args(args)

    def tuned(name: str, entries: list[ImageEntry]) -> dict[str, Any]:
        folder = written(train, entries, work / f"{name}_{tag}")
        out = runs / f"{name}_{tag}"
        summary = teach_real.fine_tune(folder, [], val.root, rtrain, out)
        row = {
            "label": f"{name}: {len(entries)} photos, {parts_in(train, entries)} parts",
            "summary": summary,
            "score": teach_real.score(out / "best.pt", test),
            "photos": [e.file_name for e in entries],
        }
        print(teach_real.table([row]), flush=True)
        return row

    rows = [tuned("start", start)]
    load_rank = os.getloadavg()
    ranking, s_per_photo = ranked_pool(runs / f"start_{tag}" / "best.pt", train, pool)
    uncertain = [e for e, _ in ranking[: args.pick]]
    chance = random.Random(args.seed + 1).sample(pool, args.pick)
    print(f"ranked {len(pool)} pool photos in {s_per_photo:.2f} s each (load {load_rank[0]:.1f})")
    for entry, u in ranking:
        print(f"  {u.score:6.2f}  {entry.file_name}  {u.reason}")
    rows.append(tuned("uncertain", start + uncertain))
    rows.append(tuned("random", start + chance))
    print(
        f"\n### Label next: {args.data_yaml}\n\n"
        f"start {args.start} seeded train photos; +{args.pick} from a pool of {args.pool} "
        f"other train photos, by uncertainty (the start model's) or at random (seed "
        f"{args.seed + 1}); each fine-tuned from {args.init} for {args.minutes:g} CPU minutes "
        f"(torch {torch.get_num_threads()} thread(s), {os.cpu_count()} cores); best.pt and "
        f"its operating point chosen on valid ({len(val.images)} photos, "
        f"{len(val.annotations)} parts), scored on test ({len(test.images)} photos, "
        f"{len(test.annotations)} parts). Ranking: {s_per_photo:.2f} s per photo.\n"
    )
    print(teach_real.table(rows))
    if args.json is not None:
        ranked = [{"photo": e.file_name, "score": u.score, "reason": u.reason} for e, u in ranking]
        atomic_write_json(args.json, {"rows": rows, "ranking": ranked, "load_rank": load_rank})
    return 0


if __name__ == "__main__":
    sys.exit(main())
