"""Apply :class:`BaslerSettings` to a GenICam node map, with fallbacks across camera generations.

Older Basler GigE cameras (the pilot piA2400-17gc of the paper) name their features
``ExposureTimeAbs``, ``GainRaw``, ``AcquisitionFrameRateAbs``; newer ones (and the pylon
emulator, which has both) use the SFNC names ``ExposureTime``, ``Gain``,
``AcquisitionFrameRate``. A missing feature is a placeholder whose ``IsValid()`` is False, so
each setting tries the new name and falls back to the old one. Every value is read back: the
report says which node took it and what the camera made of it (clamped, rounded to the
increment), or why it was not applied.
"""

from __future__ import annotations

import logging
import math
from typing import Any

from sorter_gui.hardware.basler.settings import BaslerSettings
from sorter_gui.hardware.camera import CameraError

log = logging.getLogger(__name__)

BAYER8_FORMATS = ("BayerRG8", "BayerBG8", "BayerGB8", "BayerGR8")
# pylon has used two spellings for the packed colour formats over the camera generations.
FORMAT_ALIASES = {
    "BGR8": ("BGR8", "BGR8Packed"),
    "BGR8Packed": ("BGR8Packed", "BGR8"),
    "RGB8": ("RGB8", "RGB8Packed"),
    "RGB8Packed": ("RGB8Packed", "RGB8"),
}

Report = dict[str, dict[str, Any]]


def node(nodemap: Any, name: str) -> Any | None:
    """The node called ``name``, or None where the camera does not have it."""
    if nodemap is None:
        return None
    try:
        found = nodemap.GetNode(name)
    except Exception:  # pylon raises for some malformed names; treat as absent
        return None
    if found is None:
        return None
    try:
        return found if found.IsValid() else None
    except Exception:
        return None


def first_node(nodemap: Any, *names: str) -> tuple[str, Any] | tuple[None, None]:
    for name in names:
        found = node(nodemap, name)
        if found is not None:
            return name, found
    return None, None


def _writable(n: Any) -> bool:
    try:
        return bool(n.IsWritable())
    except Exception:
        return False


def read(n: Any) -> Any:
    try:
        return n.GetValue() if n.IsReadable() else None
    except Exception:
        return None


def read_value(nodemap: Any, *names: str) -> Any:
    """The value of the first of ``names`` the camera has (None if none or unreadable)."""
    _, n = first_node(nodemap, *names)
    return None if n is None else read(n)


def set_number(n: Any, value: float, *, integer: bool) -> Any:
    """Clamp ``value`` into the node's range, round it to its increment, write, read back."""
    low, high = n.GetMin(), n.GetMax()
    clamped = min(max(value, low), high)
    if integer:
        inc = 1
        try:
            inc = int(n.GetInc()) or 1
        except Exception:
            inc = 1
        clamped = int(low + round((clamped - low) / inc) * inc)
        clamped = min(clamped, int(high))
    n.SetValue(clamped)
    return read(n)


def set_enum(n: Any, value: str) -> Any:
    n.SetValue(value)
    return read(n)


def symbolics(n: Any) -> tuple[str, ...]:
    try:
        return tuple(n.GetSymbolics())
    except Exception:
        return ()


def _apply(
    report: Report,
    key: str,
    requested: Any,
    candidates: tuple[str, ...],
    nodemap: Any,
    *,
    integer: bool = False,
    convert: Any = None,
) -> None:
    name, n = first_node(nodemap, *candidates)
    if n is None:
        report[key] = {"requested": requested, "node": None, "note": "camera has no such feature"}
        return
    if not _writable(n):
        report[key] = {
            "requested": requested,
            "node": name,
            "value": read(n),
            "note": "not writable now",
        }
        return
    value = convert(requested) if convert else requested
    try:
        got = set_number(n, value, integer=integer)
    except Exception as exc:
        report[key] = {"requested": requested, "node": name, "value": read(n), "note": str(exc)}
        return
    report[key] = {"requested": requested, "node": name, "value": got}


def _switch_off(nodemap: Any, name: str) -> None:
    n = node(nodemap, name)
    if n is not None and _writable(n) and "Off" in symbolics(n):
        try:
            n.SetValue("Off")
        except Exception as exc:
            log.debug("could not switch %s off: %s", name, exc)


def choose_pixel_format(available: tuple[str, ...], current: str | None, wanted: str) -> str:
    """The pylon pixel format to use for the app-level choice ``wanted``."""
    if wanted == "Bayer8":
        if current in BAYER8_FORMATS and current in available:
            return current
        for name in BAYER8_FORMATS:
            if name in available:
                return name
        if "Mono8" in available:
            log.warning("camera offers no 8-bit Bayer format; using Mono8 (a monochrome sensor)")
            return "Mono8"
        raise CameraError(
            f"pixel_format 'Bayer8': the camera offers none of {', '.join(BAYER8_FORMATS)} "
            f"or Mono8 (it offers {', '.join(available) or 'nothing'})"
        )
    for name in FORMAT_ALIASES.get(wanted, (wanted,)):
        if name in available:
            return name
    raise CameraError(
        f"pixel_format {wanted!r} is not offered by this camera; expected one of "
        f"{', '.join(available) or '(none)'} or 'Bayer8'"
    )


def _apply_pixel_format(report: Report, nodemap: Any, wanted: str) -> None:
    n = node(nodemap, "PixelFormat")
    if n is None:
        report["pixel_format"] = {
            "requested": wanted,
            "node": None,
            "note": "camera has no PixelFormat",
        }
        return
    current = read(n)
    chosen = choose_pixel_format(symbolics(n), current, wanted)
    if chosen != current:
        set_enum(n, chosen)
    report["pixel_format"] = {"requested": wanted, "node": "PixelFormat", "value": read(n)}


def _apply_area(report: Report, nodemap: Any, s: BaslerSettings) -> None:
    if s.width is None and s.height is None and s.offset_x is None and s.offset_y is None:
        return
    for axis, size, offset in (("x", s.width, s.offset_x), ("y", s.height, s.offset_y)):
        size_name = "Width" if axis == "x" else "Height"
        offset_name = "OffsetX" if axis == "x" else "OffsetY"
        off_node = node(nodemap, offset_name)
        if off_node is not None and _writable(off_node):
            off_node.SetValue(off_node.GetMin())  # frees the full range for the size
        if size is not None:
            _apply(report, size_name.lower(), size, (size_name,), nodemap, integer=True)
        if off_node is None:
            continue
        if offset is None and s.center:
            full = read_value(nodemap, f"{size_name}Max", f"Sensor{size_name}")
            now = read_value(nodemap, size_name)
            offset = max(0, (int(full) - int(now)) // 2) if full and now else None
        if offset is not None:
            _apply(
                report,
                f"offset_{axis}",
                offset,
                (offset_name,),
                nodemap,
                integer=True,
            )


def _apply_exposure(report: Report, nodemap: Any, exposure_us: float) -> None:
    _switch_off(nodemap, "ExposureAuto")
    name, _ = first_node(nodemap, "ExposureTime", "ExposureTimeAbs")
    if name is not None:
        _apply(report, "exposure_us", exposure_us, (name,), nodemap)
        return
    # The oldest Basler cameras only have a raw value in units of a time base.
    base = read_value(nodemap, "ExposureTimeBaseAbs")
    if base:
        _apply(
            report,
            "exposure_us",
            exposure_us,
            ("ExposureTimeRaw",),
            nodemap,
            integer=True,
            convert=lambda us: round(us / base),
        )
        return
    report["exposure_us"] = {
        "requested": exposure_us,
        "node": None,
        "note": "camera has no exposure time feature",
    }


def _apply_gain(report: Report, nodemap: Any, s: BaslerSettings) -> None:
    if s.gain_db is None and s.gain_raw is None:
        return
    _switch_off(nodemap, "GainAuto")
    selector = node(nodemap, "GainSelector")
    if selector is not None and _writable(selector) and "All" in symbolics(selector):
        set_enum(selector, "All")
    if s.gain_db is not None:
        name, _ = first_node(nodemap, "Gain", "GainAbs")
        if name is not None:
            _apply(report, "gain_db", s.gain_db, (name,), nodemap)
        else:
            report["gain_db"] = {
                "requested": s.gain_db,
                "node": None,
                "note": "camera has only GainRaw (model-specific raw units); set gain_raw",
            }
    if s.gain_raw is not None:
        _apply(report, "gain_raw", s.gain_raw, ("GainRaw",), nodemap, integer=True)


def _apply_frame_rate(report: Report, nodemap: Any, fps: float) -> None:
    enable = node(nodemap, "AcquisitionFrameRateEnable")
    if enable is not None and _writable(enable):
        enable.SetValue(True)
    _apply(report, "fps", fps, ("AcquisitionFrameRate", "AcquisitionFrameRateAbs"), nodemap)


def _apply_gige(report: Report, nodemap: Any, tl_nodemap: Any, s: BaslerSettings) -> None:
    if s.heartbeat_ms is not None:
        # The transport layer owns the heartbeat on pylon GigE devices; some cameras expose
        # the SFNC GevHeartbeatTimeout as well. The emulator and USB cameras have neither.
        _, tl = first_node(tl_nodemap, "HeartbeatTimeout")
        if tl is not None:
            _apply(
                report,
                "heartbeat_ms",
                s.heartbeat_ms,
                ("HeartbeatTimeout",),
                tl_nodemap,
                integer=True,
            )
        else:
            _apply(
                report,
                "heartbeat_ms",
                s.heartbeat_ms,
                ("GevHeartbeatTimeout",),
                nodemap,
                integer=True,
            )
    if s.packet_size is not None:
        _apply(report, "packet_size", s.packet_size, ("GevSCPSPacketSize",), nodemap, integer=True)
    if s.inter_packet_delay is not None:
        _apply(
            report, "inter_packet_delay", s.inter_packet_delay, ("GevSCPD",), nodemap, integer=True
        )


def _apply_emulation(report: Report, nodemap: Any, s: BaslerSettings) -> None:
    if s.emulation_images is None:
        return
    file_node = node(nodemap, "ImageFilename")
    if file_node is None:
        report["emulation_images"] = {
            "requested": str(s.emulation_images),
            "node": None,
            "note": "not an emulated camera; ignored",
        }
        return
    file_node.SetValue(str(s.emulation_images))
    mode = node(nodemap, "ImageFileMode")
    if mode is not None:
        mode.SetValue("On")
    selector = node(nodemap, "TestImageSelector")
    if selector is not None and "Off" in symbolics(selector):
        selector.SetValue("Off")
    report["emulation_images"] = {
        "requested": str(s.emulation_images),
        "node": "ImageFilename",
        "value": read(file_node),
    }


def apply_settings(nodemap: Any, tl_nodemap: Any, settings: BaslerSettings) -> Report:
    """Write ``settings`` (grabbing must be stopped) and return what each one became.

    Raises :class:`CameraError` only for a pixel format the camera cannot deliver; any other
    setting the camera lacks or refuses is reported, not fatal, so that one camera generation's
    missing feature does not stop the cell.
    """
    report: Report = {}
    _apply_pixel_format(report, nodemap, settings.pixel_format)
    _apply_area(report, nodemap, settings)
    if settings.exposure_us is not None:
        _apply_exposure(report, nodemap, settings.exposure_us)
    _apply_gain(report, nodemap, settings)
    if settings.fps is not None:
        _apply_frame_rate(report, nodemap, settings.fps)
    _apply_gige(report, nodemap, tl_nodemap, settings)
    _apply_emulation(report, nodemap, settings)
    report["resulting_fps"] = {
        "node": first_node(nodemap, "ResultingFrameRate", "ResultingFrameRateAbs")[0],
        "value": read_value(nodemap, "ResultingFrameRate", "ResultingFrameRateAbs"),
    }
    for key, entry in report.items():
        if entry.get("note"):
            log.info("camera setting %s: %s", key, entry["note"])
    return report


def read_back(nodemap: Any) -> dict[str, Any]:
    """The current values, whichever generation of names the camera uses."""
    values = {
        "pixel_format": read_value(nodemap, "PixelFormat"),
        "width": read_value(nodemap, "Width"),
        "height": read_value(nodemap, "Height"),
        "offset_x": read_value(nodemap, "OffsetX"),
        "offset_y": read_value(nodemap, "OffsetY"),
        "exposure_us": read_value(nodemap, "ExposureTime", "ExposureTimeAbs"),
        "gain_db": read_value(nodemap, "Gain", "GainAbs"),
        "gain_raw": read_value(nodemap, "GainRaw"),
        "fps": read_value(nodemap, "AcquisitionFrameRate", "AcquisitionFrameRateAbs"),
        "resulting_fps": read_value(nodemap, "ResultingFrameRate", "ResultingFrameRateAbs"),
    }
    return {
        k: (round(v, 4) if isinstance(v, float) and math.isfinite(v) else v)
        for k, v in values.items()
    }
