"""``sorter-calibrate``: fit, check and apply camera-to-arm calibrations (and lens models).

    sorter-calibrate fit POINTS.json --out CAL [--model homography|affine] [--lens LENS.json]
    sorter-calibrate check CAL [--camera NAME] [--image-size WxH] [--arm NAME] [--max-rms MM]
    sorter-calibrate apply CAL U V [U V ...] [--json]
    sorter-calibrate lens IMAGE [IMAGE ...] --pattern 9x6 --square-mm 20 --out LENS.json

POINTS.json is ``{"pairs": [{"pixel": [u, v], "arm": [x, y]}, ...]}``, optionally with
``"camera": {"name", "serial", "width", "height"}`` and ``"arm": {"name", "serial"}`` beside
``pairs``. Bad input ends with exit status 1 and a one-line message on stderr.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sorter_gui import cli_common
from sorter_gui.calibration.fit import (
    DEFAULT_RANSAC_THRESHOLD_MM,
    MODELS,
    CalibrationError,
    fit_planar,
)
from sorter_gui.calibration.lens import (
    LensCalibrationError,
    calibrate_from_images,
    load_lens,
    save_lens,
)
from sorter_gui.calibration.store import (
    ArmIdentity,
    CalibrationFileError,
    CameraIdentity,
    load_calibration,
    make_calibration,
    save_calibration,
)
from sorter_gui.cli_common import finite, number, positive
from sorter_gui.fileio import read_text
from sorter_gui.log import setup_logging

log = logging.getLogger(__name__)
PROG = "sorter-calibrate"
EXAMPLES = """examples:
  sorter-calibrate fit POINTS.json --out CAL [--model homography|affine] [--lens LENS.json]
  sorter-calibrate check CAL [--camera NAME] [--image-size WxH] [--arm NAME] [--max-rms MM]
  sorter-calibrate apply CAL U V [U V ...] [--json]
  sorter-calibrate lens IMAGE [IMAGE ...] --pattern 9x6 --square-mm 20 --out LENS.json

POINTS.json is {"pairs": [{"pixel": [u, v], "arm": [x, y]}, ...]}, optionally with
"camera": {"name", "serial", "width", "height"} and "arm": {"name", "serial"} beside "pairs".
Bad input ends with exit status 1 and a one-line message on stderr."""


class UsageError(ValueError):
    """Bad command-line input; printed as one line."""


def _pair(what: str, example: str):
    def parse(text: str) -> tuple[int, int]:
        try:
            a, b = (int(part) for part in text.lower().split("x"))
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected {what}, e.g. {example}, got {text!r}"
            ) from None
        if a <= 0 or b <= 0:
            raise argparse.ArgumentTypeError(f"expected positive {what}, got {text!r}")
        return a, b

    return parse


_size = _pair("WIDTHxHEIGHT", "1280x1024")
_pattern = _pair("COLSxROWS (inner corners)", "9x6")


def _identity_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--camera", help="camera name (e.g. sim, basler)")
    p.add_argument("--camera-serial", help="camera serial number")
    p.add_argument("--image-size", type=_size, metavar="WxH", help="image size in pixels")
    p.add_argument("--arm", help="arm name (e.g. sim, dobot)")
    p.add_argument("--arm-serial", help="arm serial number or port")


def build_parser() -> argparse.ArgumentParser:
    parser = cli_common.make_parser(
        PROG, "Camera-to-arm calibration for the sorting cell.", epilog=EXAMPLES
    )
    sub = cli_common.add_subcommands(parser)

    fit = sub.add_parser("fit", help="fit a calibration to point pairs")
    fit.add_argument(
        "points", type=Path, help='JSON: {"pairs": [{"pixel": [u, v], "arm": [x, y]}]}'
    )
    fit.add_argument("--out", type=Path, required=True, help="calibration file (.json or .toml)")
    fit.add_argument("--model", choices=MODELS, default="homography",
                     help="homography (default; follows a tilted camera) or affine")  # fmt: skip
    fit.add_argument(
        "--ransac-threshold", type=positive, default=DEFAULT_RANSAC_THRESHOLD_MM, metavar="MM",
        help="a point further than this from the fit is an outlier (default %(default)s mm)",
    )  # fmt: skip
    fit.add_argument("--gripper-offset", type=number(-360.0, 360.0), default=0.0, metavar="DEG",
                     help="gripper mounting offset in degrees")  # fmt: skip
    fit.add_argument("--lens", type=Path, help="lens model from sorter-calibrate lens")
    _identity_args(fit)

    check = sub.add_parser("check", help="validate a calibration file and print its errors")
    check.add_argument("cal", type=Path, help="the calibration file")
    check.add_argument("--max-rms", type=number(0.0), metavar="MM", help="fail above this fit RMS")
    _identity_args(check)

    apply = sub.add_parser("apply", help="table position (mm) of pixels")
    apply.add_argument("cal", type=Path, help="the calibration file")
    apply.add_argument("coords", nargs="+", type=finite, metavar="U V", help="pixel pairs")
    apply.add_argument("--json", action="store_true", help="print [[x, y], ...]")

    lens = sub.add_parser("lens", help="lens-distortion model from checkerboard images")
    lens.add_argument("images", nargs="+", type=Path, help="checkerboard images")
    lens.add_argument("--pattern", type=_pattern, required=True, metavar="COLSxROWS",
                      help="inner corners of the checkerboard, e.g. 9x6")  # fmt: skip
    lens.add_argument("--square-mm", type=positive, required=True,
                      help="checker square size in mm")  # fmt: skip
    lens.add_argument("--out", type=Path, required=True, help="lens model file to write (.json)")
    return parser


def _read_points(path: Path) -> dict[str, Any]:
    text = read_text(path, "points file", UsageError)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UsageError(f"{path}: cannot read points file: {exc}") from None
    if not isinstance(data, dict) or not isinstance(data.get("pairs"), list):
        raise UsageError(f"{path}: key 'pairs': expected a list of {{pixel, arm}} objects")
    for i, pair in enumerate(data["pairs"]):
        if not isinstance(pair, dict) or "pixel" not in pair or "arm" not in pair:
            raise UsageError(
                f'{path}: key \'pairs.{i}\': expected {{"pixel": [u, v], "arm": [x, y]}}'
            )
        for key in ("pixel", "arm"):
            value = pair[key]
            if (
                not isinstance(value, list)
                or len(value) != 2
                or not all(isinstance(c, int | float) and not isinstance(c, bool) for c in value)
            ):
                raise UsageError(
                    f"{path}: key 'pairs.{i}.{key}': expected two numbers, got {value!r}"
                )
    return data


def _identities(args: argparse.Namespace, data: dict[str, Any], source: str):
    try:
        cam = CameraIdentity.model_validate(data.get("camera") or {})
        arm = ArmIdentity.model_validate(data.get("arm") or {})
    except ValueError as exc:
        raise UsageError(f"{source}: camera/arm identity: {exc}".replace("\n", " ")) from None
    size = getattr(args, "image_size", None)
    cam = cam.model_copy(
        update={
            k: v
            for k, v in {
                "name": args.camera,
                "serial": args.camera_serial,
                "width": size[0] if size else None,
                "height": size[1] if size else None,
            }.items()
            if v is not None
        }
    )
    arm = arm.model_copy(
        update={k: v for k, v in {"name": args.arm, "serial": args.arm_serial}.items() if v}
    )
    return cam, arm


def _fit(args: argparse.Namespace) -> int:
    data = _read_points(args.points)
    cam, arm = _identities(args, data, str(args.points))
    lens = load_lens(args.lens) if args.lens else None
    pixels = [p["pixel"] for p in data["pairs"]]
    arms = [p["arm"] for p in data["pairs"]]
    size = (cam.width, cam.height) if cam.width and cam.height else None
    fit = fit_planar(
        np.asarray(pixels, dtype=np.float64).reshape(-1, 2),
        np.asarray(arms, dtype=np.float64).reshape(-1, 2),
        model=args.model,
        ransac_threshold_mm=args.ransac_threshold,
        lens=lens,
        gripper_offset_deg=args.gripper_offset,
        image_size=size,
    )
    save_calibration(args.out, make_calibration(fit, cam, arm))
    print(fit.summary())
    print(f"wrote {args.out}")
    return 0


def _check(args: argparse.Namespace) -> int:
    given: dict[str, Any] = {}
    cam, arm = _identities(args, given, "command line")
    cal = load_calibration(
        args.cal,
        camera=cam if cam.model_dump(exclude_none=True) else None,
        arm=arm if arm.model_dump(exclude_none=True) else None,
    )
    print(f"{args.cal}: valid")
    print(cal.summary())
    if args.max_rms is not None and cal.fit.rms_mm > args.max_rms:
        print(
            f"sorter-calibrate: {args.cal}: fit RMS {cal.fit.rms_mm:.3f} mm is above "
            f"--max-rms {args.max_rms:g} mm",
            file=sys.stderr,
        )
        return 1
    return 0


def _apply(args: argparse.Namespace) -> int:
    if len(args.coords) % 2:
        raise UsageError(f"pixels come in U V pairs, got {len(args.coords)} numbers")
    cal = load_calibration(args.cal)
    uv = np.asarray(args.coords, dtype=np.float64).reshape(-1, 2)
    if not np.all(np.isfinite(uv)):
        raise UsageError("pixel coordinates must be finite numbers")
    xy = cal.mapping.pixel_to_table(uv)
    if args.json:
        print(json.dumps([[round(float(x), 4), round(float(y), 4)] for x, y in xy]))
    else:
        for (u, v), (x, y) in zip(uv, xy, strict=True):
            print(f"{u:g} {v:g} -> {x:.3f} {y:.3f} mm")
    return 0


def _lens(args: argparse.Namespace) -> int:
    import cv2

    images = []
    for path in args.images:
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise UsageError(f"{path}: cannot read image")
        images.append(image)
    if args.square_mm <= 0:
        raise UsageError(f"--square-mm must be > 0, got {args.square_mm}")

    model = calibrate_from_images(images, args.pattern, args.square_mm)
    save_lens(args.out, model)
    print(
        f"lens model from {model.views} of {len(images)} images: reprojection RMS "
        f"{model.rms_px:.3f} px; dist_coeffs {np.round(model.dist_coeffs, 5).tolist()}"
    )
    print(f"wrote {args.out}")
    return 0


COMMANDS = {"fit": _fit, "check": _check, "apply": _apply, "lens": _lens}


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        log_file = cli_common.log_file(args, PROG)
    except cli_common.UsageError as exc:
        return cli_common.fail(PROG, exc)
    setup_logging(cli_common.log_level(args, logging.WARNING), log_file)
    try:
        return COMMANDS[args.command](args)
    except (UsageError, CalibrationError, CalibrationFileError, LensCalibrationError) as exc:
        print(f"sorter-calibrate: {exc}".replace("\n", "; "), file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"sorter-calibrate: {exc}".replace("\n", "; "), file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
