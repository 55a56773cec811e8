"""Render the simulated table or a synthetic sample to an image file, to look at.

python -m sorter_gui.sim table --seed 3 --parts 24 --save-scene t.json [--out t.png]
python -m sorter_gui.sim table --table apart --seed 3 --parts 12 --out t.png [--marker] [--tool X Y]
python -m sorter_gui.sim table --scene t.json --out t.png
python -m sorter_gui.sim synth --seed 3 --out sample.png [--labels]

Both take --angles any|paper (parts at any angle, the default, or near the four classes).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from sorter_gui.domain.arm import Pose
from sorter_gui.domain.catalogue import PAPER_PARTS
from sorter_gui.fileio import atomic_write_bytes
from sorter_gui.sim.camera import SimCamera
from sorter_gui.sim.hostile import HOSTILE_DEFAULTS, make_hostile_scene
from sorter_gui.sim.scene_file import read_scene_file, write_scene_file
from sorter_gui.sim.synth import PartAnnotation, synth_sample
from sorter_gui.sim.world import SimScene, SimWorld, make_scene
from sorter_gui.vision.detection import combined_label


def draw_labels(
    image: np.ndarray, labels: list[PartAnnotation], names: Sequence[str] = PAPER_PARTS
) -> np.ndarray:
    """Label boxes over ``image``; ``names``: what the labels' categories index."""
    out = image.copy()
    for lab in labels:
        x, y, w, h = lab.bbox_xywh
        text = combined_label(lab.category, lab.direction, names)
        cv2.rectangle(out, (int(x), int(y)), (int(x + w), int(y + h)), (0, 0, 255), 1)
        cv2.putText(out, text, (int(x), int(y) - 3),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 255), 1, cv2.LINE_AA)  # fmt: skip
    return out


def write_image(path: Path, image: np.ndarray) -> None:
    try:
        ok, data = cv2.imencode(path.suffix or ".png", image)
    except cv2.error:
        ok = False
    if not ok:
        raise ValueError(f"{path}: cannot encode an image with suffix {path.suffix!r}")
    atomic_write_bytes(path, data.tobytes())


def table_scene(args: argparse.Namespace) -> SimScene:
    if args.scene is not None:
        return read_scene_file(args.scene)
    if args.table == "apart":
        return make_scene(args.seed, args.parts, angles=args.angles, names=args.names)
    given = {"strangers": args.strangers, "heaps": args.heaps, "bump_px": args.bump_px}
    settings = replace(HOSTILE_DEFAULTS, **{k: v for k, v in given.items() if v is not None})
    return make_hostile_scene(args.seed, args.parts, settings, angles=args.angles, names=args.names)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sorter_gui.sim", description=__doc__)
    sub = parser.add_subparsers(dest="what", required=True)
    table = sub.add_parser("table", help="the simulated camera's view of a seeded table")
    table.add_argument("--parts", type=int, default=12)
    table.add_argument("--marker", action="store_true", help="show the calibration marker")
    table.add_argument("--tool", type=float, nargs=2, metavar=("X", "Y"), help="tool over x, y")
    table.add_argument(
        "--table",
        choices=("apart", "hostile"),
        default="hostile",
        help="hostile (default): touching, heaps, strangers, light; apart: parts 4 mm apart",
    )
    table.add_argument("--strangers", type=int, default=None, help="hostile: how many strangers")
    table.add_argument("--heaps", type=int, default=None, help="hostile: parts lying on another")
    table.add_argument("--bump-px", type=float, default=None, help="hostile: bump the camera")
    table.add_argument(
        "--save-scene",
        type=Path,
        default=None,
        metavar="FILE",
        help="write the table as a JSON scene file (sorter-job --sim --scene FILE)",
    )
    table.add_argument("--scene", type=Path, default=None, metavar="FILE", help="draw this scene")
    synth = sub.add_parser("synth", help="one synthetic training sample")
    synth.add_argument("--labels", action="store_true", help="draw the label boxes")
    for p in (table, synth):
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--width", type=int, default=1280)
        p.add_argument("--height", type=int, default=1024)
        p.add_argument("--angles", choices=("any", "paper"), default="any")
        p.add_argument(
            "--names",
            nargs="+",
            default=list(PAPER_PARTS),
            metavar="PART",
            help="the parts to draw (any of sim.looks.renderable_parts(); default the paper's)",
        )
        p.add_argument("--out", type=Path, required=p is synth)
    args = parser.parse_args(argv)
    if args.what == "table" and args.out is None and args.save_scene is None:
        parser.error("table: give --out, --save-scene or both")
    try:
        if args.what == "table":
            scene = table_scene(args)
            if args.save_scene is not None:
                write_scene_file(args.save_scene, scene)
                print(f"wrote {args.save_scene}")
            if args.out is None:
                return 0
            world = SimWorld(scene)
            if args.tool:
                world.set_tool_pose(Pose(args.tool[0], args.tool[1], -40.0, 0.0))
            world.tool_marker_visible = args.marker
            image = SimCamera(world, args.width, args.height, fps=None).render()
        else:
            names = tuple(args.names)
            image, labels = synth_sample(
                args.seed, args.width, args.height, angles=args.angles, catalogue=names
            )
            if args.labels:
                image = draw_labels(image, labels, names)
        write_image(args.out, image)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
