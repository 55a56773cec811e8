"""The ``classic`` detector backend (entry point ``sorter_gui.detectors``) and the model file
the ``diffddet`` one (:mod:`sorter_gui.vision.diffddet.backend`) loads.

A detector backend is ``create(config: AppConfig) -> Detector``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path

from sorter_gui import plugins, shipped
from sorter_gui.config import AppConfig, ConfigError
from sorter_gui.vision.classic import ClassicDetector
from sorter_gui.vision.detection import Detector

log = logging.getLogger(__name__)

DetectorFactory = Callable[[AppConfig], Detector]


def detector_backend(name: str) -> DetectorFactory:
    """The installed detector backend ``name`` (:class:`plugins.UnknownBackendError` if none)."""
    return plugins.load(plugins.DETECTOR, name)


def model_file(config: AppConfig) -> Path:
    """The DiffDDet checkpoint: ``detector.model``, else the one shipped with the package."""
    return config.detector.model if config.detector.model is not None else shipped.model_file()


def create_classic(config: AppConfig) -> Detector:
    """The ``classic`` backend: the classical detector with a rule per part of ``[parts]``."""
    return classic_detector(config)


def classic_detector(config: AppConfig, fallback_for: Path | None = None) -> Detector:
    """The classical detector with a rule per part of ``[parts]`` (the paper's parts' rules
    without ``[parts]``). ``fallback_for``: the model it stands in for. A part with no rule is
    a :class:`ConfigError` naming it."""
    names = config.part_names
    if names is None:
        log.info("detector: classical (the paper's parts)")
        return ClassicDetector()
    missing = [n for n in names if config.classic_rule(n) is None]
    if missing:
        instead = (
            f"the DiffDDet model {fallback_for} cannot be used (see the log) and "
            if fallback_for is not None
            else ""
        )
        raise ConfigError(
            f"parts.{missing[0]}.classic: {instead}the classical detector has no rule for "
            f"{', '.join(missing)}; expected a [parts.<name>.classic] table (hue, min_width_px, "
            "max_width_px) for each"
            + (", or a DiffDDet model of these parts" if fallback_for is not None else "")
        )
    rules = [config.classic_rule(n) for n in names]
    log.info("detector: classical (%s)", "; ".join(r.describe() for r in rules if r))
    return ClassicDetector(rules=[r for r in rules if r is not None])
