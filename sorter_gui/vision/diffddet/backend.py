"""The ``diffddet`` detector backend (entry point ``sorter_gui.detectors``): DiffDDet, falling
back to the classical detector when its model is absent, does not load or is below
``detector.min_map50``."""

from __future__ import annotations

import logging
from pathlib import Path

from sorter_gui.config import AppConfig, ConfigError
from sorter_gui.domain.catalogue import CatalogueError, check_catalogue
from sorter_gui.vision.detection import Detector
from sorter_gui.vision.detector_backends import classic_detector, model_file
from sorter_gui.vision.diffddet.checkpoint import (
    PoisonedCheckpointError,
    read_checkpoint,
    recorded_val,
)
from sorter_gui.vision.diffddet.detector import load_detector

log = logging.getLogger(__name__)


def create(config: AppConfig) -> Detector:
    """DiffDDet from ``detector.model`` (default: the shipped model); the classical detector
    when it is absent, does not load or is below ``detector.min_map50``. A model that loads but
    must never run (NaN weights, a recorded mAP that is not a finite number, a network too large
    to build) is a :class:`ConfigError`, not a fallback."""
    det = config.detector
    model = model_file(config)
    if not Path(model).is_file():
        log.warning("DiffDDet model %s not found: using the classical detector instead", model)
    elif (problem := _below_quality(model, det.min_map50)) is not None:
        log.warning("DiffDDet model %s %s: using the classical detector instead", model, problem)
    else:
        try:
            detector = load_detector(
                model,
                device=det.device,
                steps=det.steps,
                score_threshold=det.score_threshold,
            )
        except PoisonedCheckpointError as exc:
            raise ConfigError(f"detector.model: {exc}") from None
        except Exception as exc:  # any other failure to load falls back, loudly
            log.warning(
                "DiffDDet model %s could not be loaded (%s): using the classical detector",
                model,
                exc,
            )
        else:
            check_model_parts(config, model, detector.part_names)
            log.info("detector: DiffDDet from %s", model)
            return detector
    return classic_detector(config, fallback_for=model)


def check_model_parts(config: AppConfig, model: Path, parts: tuple[str, ...]) -> None:
    """A model whose parts are not the config's ``[parts]`` is refused, naming both lists."""
    configured = config.part_names
    if configured is None:
        return
    try:
        check_catalogue(parts, configured, model=f"the model {model}", config="[parts]")
    except CatalogueError as exc:
        raise ConfigError(f"detector.model: {exc}") from None


def _below_quality(model: Path, min_map50: float | None) -> str | None:
    """Why the checkpoint's recorded validation result is not good enough, or None."""
    if min_map50 is None:
        return None
    try:
        payload = read_checkpoint(model)
    except Exception as exc:  # unreadable: load_detector reports it properly
        log.debug("no recorded validation in %s: %s", model, exc)
        return None
    try:
        val = recorded_val(payload, model)
    except PoisonedCheckpointError as exc:
        raise ConfigError(f"detector.model: {exc}") from None
    recorded = val.get("category_direction_map50")
    if recorded is None:
        return "records no validation mAP50"
    if recorded < min_map50:
        return f"records validation mAP50 {recorded:.3f} < detector.min_map50 {min_map50:g}"
    return None
