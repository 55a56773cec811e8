"""``sorter-camera``: list cameras, show a camera's settings, grab frames to PNG files.

Examples::

    PYLON_CAMEMU=1 sorter-camera list
    sorter-camera info --backend basler --serial 0815-0000
    sorter-camera grab --backend folder --folder recorded/ --frames 10 --out /tmp/frames
    sorter-camera grab --backend sim --frames 5 --out /tmp/sim
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2

from sorter_gui import cli_common, paths, plugins
from sorter_gui.cli_common import integer, number
from sorter_gui.config import CameraConfig, ConfigError
from sorter_gui.fileio import atomic_write_bytes, atomic_write_text
from sorter_gui.hardware.camera import Camera, CameraDisconnected, CameraError, Frame
from sorter_gui.hardware.camera_factory import make_camera

log = logging.getLogger(__name__)


UsageError = cli_common.UsageError  # bad command-line input: one line, exit status 2
PROG = "sorter-camera"
EXAMPLES = """examples:
  PYLON_CAMEMU=1 sorter-camera list
  sorter-camera info --backend basler --serial 0815-0000
  sorter-camera grab --backend folder --folder recorded/ --frames 10 --out /tmp/frames
  sorter-camera grab --backend sim --frames 5"""
MAX_SIDE = 16_384  # pixels: a larger frame is a typo, and would not fit in memory as BGR

_side = integer(1, MAX_SIDE)
_fps = number(above=0.0, high=200.0)
_exposure = number(above=0.0, high=10_000_000.0)
_gain = number(-100.0, 100.0)


def _add_camera_options(p: argparse.ArgumentParser, required: bool = True) -> None:
    p.add_argument(
        "--backend",
        choices=plugins.installed(plugins.CAMERA),
        required=required,
        help="which camera: a Basler (pypylon), a folder of images or a video, the simulation",
    )
    p.add_argument("--serial", help="basler: serial number (default: the first camera found)")
    p.add_argument("--folder", type=Path, help="folder: a folder of images or a video file")
    p.add_argument("--settings", type=Path, help="basler: app-level settings file (TOML)")
    p.add_argument("--fps", type=_fps, help="frame rate (default 17)")
    p.add_argument("--exposure-us", type=_exposure, help="basler: exposure time in µs")
    p.add_argument("--gain-db", type=_gain, help="basler: gain in dB")
    p.add_argument("--width", type=_side, help="image width in pixels")
    p.add_argument("--height", type=_side, help="image height in pixels")
    p.add_argument(
        "--emulation-images",
        type=Path,
        help="basler emulator only: feed this image file or folder instead of the test pattern",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = cli_common.make_parser(
        PROG,
        "List cameras, show a camera's settings, grab frames to PNG files.",
        epilog=EXAMPLES,
    )
    sub = cli_common.add_subcommands(parser)

    p_list = sub.add_parser("list", help="list Basler cameras (emulated ones with PYLON_CAMEMU)")
    p_list.add_argument("--json", action="store_true", help="one JSON object per camera")

    p_info = sub.add_parser(
        "info", help="without --backend: the environment; with it: the camera's settings"
    )
    _add_camera_options(p_info, required=False)
    p_info.add_argument("--save-settings", type=Path, help="basler: write app-level settings")
    p_info.add_argument("--export-pfs", type=Path, help="basler: write the camera's .pfs file")

    p_grab = sub.add_parser("grab", help="grab frames to PNG files, one JSON line per frame")
    _add_camera_options(p_grab)
    p_grab.add_argument(
        "--frames", type=integer(1, 1_000_000), required=True, help="how many frames to grab"
    )
    p_grab.add_argument(
        "--out",
        type=Path,
        default=None,
        help=f"output folder (default: a new folder in {paths.frames_dir()})",
    )
    p_grab.add_argument(
        "--timeout",
        type=number(above=0.0, high=86_400.0),
        default=30.0,
        help="give up after this many seconds",
    )
    return parser


# --- building the camera ---------------------------------------------------------------


def _camera_config(args: argparse.Namespace) -> CameraConfig:
    values: dict[str, Any] = {"backend": args.backend}
    for key in ("serial", "folder", "fps", "exposure_us", "gain_db", "width", "height"):
        value = getattr(args, key, None)
        if value is not None:
            values[key] = value
    return CameraConfig.model_validate(values)


def _basler_settings(args: argparse.Namespace, config: CameraConfig) -> Any:
    # deferred: pypylon loads only for a Basler camera
    from sorter_gui.hardware.basler import BaslerSettings, load_settings

    overrides: dict[str, Any] = {}
    if args.emulation_images is not None:
        if not args.emulation_images.exists():
            raise UsageError(f"--emulation-images {args.emulation_images}: no such file or folder")
        overrides["emulation_images"] = args.emulation_images.resolve()
    if args.settings is None:
        return BaslerSettings.from_camera_config(config, **overrides)
    base = load_settings(args.settings)
    # Options given on the command line win over the file.
    for key in ("fps", "exposure_us", "gain_db", "width", "height"):
        if getattr(args, key, None) is not None:
            overrides[key] = getattr(args, key)
    return base.model_copy(update=overrides)


def make_cli_camera(args: argparse.Namespace) -> Camera:

    if args.backend == "folder" and args.folder is None:
        raise UsageError("--backend folder needs --folder DIR (a folder of images or a video)")
    if args.backend != "basler":
        for option in ("serial", "settings", "emulation_images", "exposure_us", "gain_db"):
            if getattr(args, option, None) is not None:
                flag = "--" + option.replace("_", "-")
                raise UsageError(f"{flag} applies to --backend basler only")
    config = _camera_config(args)
    settings = _basler_settings(args, config) if args.backend == "basler" else None
    return make_camera(config, basler_settings=settings, loop=True)


# --- commands --------------------------------------------------------------------------


def cmd_list(args: argparse.Namespace) -> int:
    # deferred: pypylon loads only for a Basler camera
    from sorter_gui.hardware.basler import list_devices

    devices = list_devices()
    if args.json:
        for device in devices:
            print(json.dumps(device.as_dict()))
        return 0
    if not devices:
        hint = "" if os.environ.get("PYLON_CAMEMU") else " (PYLON_CAMEMU=1 adds an emulated one)"
        print(f"no Basler cameras found{hint}")
        return 0
    print(f"{'serial':<12} {'model':<18} {'class':<16} {'address':<15} name")
    for d in devices:
        print(
            f"{d.serial:<12} {d.model:<18} {d.device_class:<16} {d.address or '-':<15} "
            f"{d.user_name or d.friendly_name}{'  (emulated)' if d.emulated else ''}"
        )
    print("also available: --backend folder --folder DIR, --backend sim")
    return 0


def _environment() -> dict[str, Any]:
    from importlib.metadata import version

    from pypylon import pylon

    # deferred: pypylon loads only for a Basler camera
    from sorter_gui.hardware.basler import list_devices

    return {
        "pypylon": version("pypylon"),
        "pylon": pylon.GetPylonVersionString(),
        "opencv": cv2.__version__,
        "PYLON_CAMEMU": os.environ.get("PYLON_CAMEMU"),
        "basler_cameras": [d.as_dict() for d in list_devices()],
        "backends": list(plugins.installed(plugins.CAMERA)),
    }


def cmd_info(args: argparse.Namespace) -> int:
    if args.backend is None:
        for option in ("save_settings", "export_pfs", "serial", "folder"):
            if getattr(args, option) is not None:
                raise UsageError(f"--{option.replace('_', '-')} needs --backend")
        print(json.dumps(_environment(), indent=2))
        return 0
    if args.backend != "basler" and (args.save_settings or args.export_pfs):
        raise UsageError("--save-settings and --export-pfs apply to --backend basler only")
    camera = make_cli_camera(args)
    with camera:
        info = camera.info()
        if args.save_settings is not None:
            info["saved_settings"] = str(camera.save_settings(args.save_settings))  # type: ignore[attr-defined]
        if args.export_pfs is not None:
            info["exported_pfs"] = str(camera.export_pfs(args.export_pfs))  # type: ignore[attr-defined]
    print(json.dumps(info, indent=2, default=str))
    return 0


def frame_record(frame: Frame, file_name: str) -> dict[str, Any]:
    return {
        "id": frame.frame_id,
        "timestamp": round(frame.timestamp_s, 6),
        "width": frame.width,
        "height": frame.height,
        "skipped": frame.skipped,
        "file": file_name,
    }


def write_png(path: Path, image: Any) -> None:
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise CameraError(f"{path}: PNG encoding failed")
    atomic_write_bytes(path, data.tobytes())


def cmd_grab(args: argparse.Namespace) -> int:
    camera = make_cli_camera(args)
    if args.out is None:
        out = paths.frames_dir() / time.strftime("%Y%m%d-%H%M%S")
        print(f"{PROG}: frames go to {out}", file=sys.stderr)
    else:
        out = cli_common.output_dir(args.out, "--out")
    out.mkdir(parents=True, exist_ok=True)
    records: list[str] = []
    deadline = time.monotonic() + args.timeout
    with camera:
        while len(records) < args.frames:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise CameraError(
                    f"only {len(records)} of {args.frames} frames within --timeout {args.timeout} s"
                )
            try:
                frame = camera.grab(timeout_s=min(remaining, 5.0))
            except TimeoutError as exc:
                log.warning("%s", exc)
                continue
            except CameraDisconnected as exc:  # the Basler backend reconnects on later grabs
                log.warning("%s", exc)
                continue
            name = f"frame_{len(records):06d}.png"
            write_png(out / name, frame.image)
            line = json.dumps(frame_record(frame, name))
            records.append(line)
            print(line, flush=True)
    atomic_write_text(out / "frames.jsonl", "\n".join(records) + "\n")
    return 0


COMMANDS = {"list": cmd_list, "info": cmd_info, "grab": cmd_grab}


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        cli_common.start_logging(args, PROG)
        return COMMANDS[args.command](args)
    except UsageError as exc:
        return cli_common.fail(PROG, exc)
    except (CameraError, ConfigError) as exc:
        print(f"sorter-camera: {exc}", file=sys.stderr)
        return 1
    except ValueError as exc:  # pydantic validation of option values
        print(f"sorter-camera: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # output piped into `head`
        return 0


if __name__ == "__main__":
    sys.exit(main())
