"""DiffDDet: diffusion-based directional detection (the paper's section III).

``load_detector(path, device="cpu", steps=1, score_threshold=None)`` is the product's entry
point (``score_threshold`` None: the model's own operating point; ``detector.catalogue``: the
model's parts); ``read_catalogue(path)`` reads what a
checkpoint detects without building it; ``CheckpointError`` is raised for a corrupt, foreign or
mismatched checkpoint file.
"""

from __future__ import annotations

from sorter_gui.vision.diffddet.checkpoint import CheckpointError, ModelCatalogue, read_catalogue
from sorter_gui.vision.diffddet.detector import DiffDDetDetector, load_detector

__all__ = [
    "CheckpointError",
    "DiffDDetDetector",
    "ModelCatalogue",
    "load_detector",
    "read_catalogue",
]
