"""App-level Basler settings: what the operator chooses, independent of the camera model.

These are saved as TOML (not as a .pfs) because a .pfs written by one camera model does not
load on another; each value is applied by :mod:`.features` with fallbacks across camera
generations and read back.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field

from sorter_gui.config import CameraConfig, StrictModel, load_toml, save_toml

#: ``"Bayer8"`` picks whichever 8-bit Bayer layout the sensor offers; a full pylon name
#: (``"BayerRG8"``, ``"Mono8"``, ``"BGR8Packed"`` …) asks for exactly that one.
PixelFormatChoice = str


class BaslerSettings(StrictModel):
    """Settings applied to a Basler camera at open and again after every reconnect.

    ``None`` leaves the camera's own value alone.
    """

    pixel_format: PixelFormatChoice = "Bayer8"
    exposure_us: float | None = Field(None, gt=0)
    gain_db: float | None = None
    gain_raw: int | None = Field(
        None, ge=0, description="older cameras (GainRaw only); used when gain_db cannot be"
    )
    fps: float | None = Field(17.0, gt=0, le=1000)
    width: int | None = Field(None, gt=0)
    height: int | None = Field(None, gt=0)
    offset_x: int | None = Field(None, ge=0)
    offset_y: int | None = Field(None, ge=0)
    center: bool = Field(True, description="centre the image area when no offset is given")
    heartbeat_ms: int | None = Field(
        3000, ge=500, description="GigE heartbeat timeout; ignored where the node is missing"
    )
    packet_size: int | None = Field(None, ge=576, le=16000, description="GigE only")
    inter_packet_delay: int | None = Field(None, ge=0, description="GigE only, ticks")
    # Only the pylon camera emulator has these nodes; real cameras ignore them.
    emulation_images: Path | None = Field(
        None, description="emulator only: an image file or a folder played in name order"
    )
    # Fault handling.
    watchdog_s: float | None = Field(
        None, gt=0, description="no frame for this long counts as a removal (None: automatic)"
    )
    reconnect: bool = True
    reconnect_backoff_s: tuple[float, float] = Field(
        (0.25, 8.0), description="first and longest wait between reconnect tries"
    )
    grab_strategy: Literal["latest", "latest_images", "one_by_one"] = Field(
        "latest",
        description="latest: LatestImageOnly (never lags); latest_images: the newest "
        "output_queue_size frames (rides out a late grab, lags at most that many); "
        "one_by_one: every frame in order",
    )
    output_queue_size: int = Field(2, ge=1, le=64, description="latest_images only")

    def effective_watchdog_s(self) -> float:
        if self.watchdog_s is not None:
            return self.watchdog_s
        period = 1.0 / self.fps if self.fps else 0.1
        exposure = (self.exposure_us or 0.0) / 1e6
        return max(3.0, 10 * period, 4 * exposure)

    @classmethod
    def from_camera_config(cls, config: CameraConfig, **overrides: object) -> BaslerSettings:
        """The settings implied by the application's ``[camera]`` section."""
        values: dict[str, object] = {
            "fps": config.fps,
            "exposure_us": config.exposure_us,
            "gain_db": config.gain_db,
            "width": config.width,
            "height": config.height,
        }
        values.update(overrides)
        return cls.model_validate(values)


def load_settings(path: str | Path) -> BaslerSettings:
    """Read settings saved by :func:`save_settings` (validated; errors name file and key)."""
    return load_toml(path, BaslerSettings)


def save_settings(path: str | Path, settings: BaslerSettings) -> Path:
    """Write ``settings`` as TOML, atomically."""
    return save_toml(path, settings)
