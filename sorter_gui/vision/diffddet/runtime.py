"""Where DiffDDet's network runs: eager PyTorch, or ONNX Runtime on the exported graphs.

Both take the same inputs and give the same outputs (torch tensors), so the detector's
sampling, box renewal, NMS and the refiner's crops are one code path in front of either.
The exported graphs (``onnx_export``) are used when their sidecar sits beside the checkpoint,
names the checkpoint as it is now (SHA-256), and ``onnxruntime`` is installed (the ``fast``
extra); otherwise eager PyTorch.
"""

from __future__ import annotations

import importlib.util
import json
import logging
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sorter_gui.fileio import read_text
from sorter_gui.vision.angle_refiner import AngleRefiner
from sorter_gui.vision.diffddet.head import StageOutput
from sorter_gui.vision.diffddet.model import DiffDDet
from sorter_gui.vision.diffddet.onnx_export import (
    FEATURES,
    SIDECAR_FORMAT,
    SIDECAR_VERSION,
    file_sha256,
    sidecar_path,
)

log = logging.getLogger(__name__)

TORCH = "torch"
ONNXRUNTIME = "onnxruntime"
RUNTIMES = ("auto", TORCH, ONNXRUNTIME)


class TorchNetwork:
    """The checkpoint's network in eager PyTorch."""

    runtime = TORCH

    def __init__(self, model: DiffDDet, refiner: AngleRefiner | None) -> None:
        self.model = model
        self.refiner = refiner
        self.device = next(model.parameters()).device

    def features(self, images: np.ndarray) -> list[torch.Tensor]:
        """images: uint8 BGR (B, H, W, 3) at the network input size."""
        batch = torch.from_numpy(images).to(self.device).permute(0, 3, 1, 2).float().contiguous()
        return self.model.features(batch)

    def head(self, feats: list[torch.Tensor], boxes: torch.Tensor, t: torch.Tensor) -> StageOutput:
        return self.model.last_stage(feats, boxes, t)

    def refine(self, crops: np.ndarray) -> np.ndarray:
        """uint8 BGR crops (N, S, S, 3) → the refiner's vectors (N, 2)."""
        assert self.refiner is not None
        batch = torch.from_numpy(crops).to(self.device).permute(0, 3, 1, 2).float()
        return self.refiner(batch).float().cpu().numpy()


class OrtNetwork:
    """The exported graphs on ONNX Runtime's CPU provider."""

    runtime = ONNXRUNTIME

    def __init__(self, folder: Path, sidecar: dict[str, Any], threads: int) -> None:
        import onnxruntime as ort  # deferred: optional (the fast extra), loaded with a model

        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        options.log_severity_level = 3
        # no busy-waiting between ops: the detector shares the CPU with the camera and the GUI
        # (on the loaded 2-core machine spinning threads made a frame ~15 % slower)
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")

        def session(name: str) -> Any:
            return ort.InferenceSession(
                str(folder / sidecar["files"][name]), options, providers=["CPUExecutionProvider"]
            )

        self._backbone = session("backbone")
        self._head = session("head")
        self._refiner = session("refiner") if "refiner" in sidecar["files"] else None
        self._outputs = list(sidecar["head_outputs"])
        self.num_proposals = int(sidecar["num_proposals"])

    @property
    def has_refiner(self) -> bool:
        return self._refiner is not None

    def features(self, images: np.ndarray) -> list[torch.Tensor]:
        out = self._backbone.run(None, {"image": np.ascontiguousarray(images)})
        return [torch.from_numpy(f) for f in out]

    def head(self, feats: list[torch.Tensor], boxes: torch.Tensor, t: torch.Tensor) -> StageOutput:
        if boxes.shape[1] != self.num_proposals:
            raise ValueError(
                f"the exported head takes {self.num_proposals} proposals, got {boxes.shape[1]}"
            )
        feed = {name: f.numpy() for name, f in zip(FEATURES, feats, strict=True)}
        feed["boxes"] = boxes.float().numpy()
        feed["t"] = t.to(torch.int64).numpy()
        out = dict(zip(self._outputs, self._head.run(None, feed), strict=True))
        return StageOutput(
            torch.from_numpy(out["logits"]),
            torch.from_numpy(out["boxes"]),
            None if "directions" not in out else torch.from_numpy(out["directions"]),
            None if "angles" not in out else torch.from_numpy(out["angles"]),
            torch.empty(0),
        )

    def refine(self, crops: np.ndarray) -> np.ndarray:
        assert self._refiner is not None
        return self._refiner.run(None, {"crops": np.ascontiguousarray(crops)})[0]


def onnxruntime_installed() -> bool:
    try:
        return importlib.util.find_spec("onnxruntime") is not None
    except ValueError:  # a module entry without a spec (one blocked on purpose)
        return False


def exported_sidecar(checkpoint: str | Path) -> tuple[dict[str, Any] | None, str]:
    """The checkpoint's export sidecar, or None and why it cannot be used."""
    path = sidecar_path(checkpoint)
    if not path.is_file():
        return None, f"no export beside it ({path.name}; sorter-train export --format onnx)"
    try:
        sidecar = json.loads(read_text(path, "the export sidecar"))
    except (OSError, ValueError) as exc:
        return None, f"{path}: not readable as an export sidecar ({exc})"
    if (
        not isinstance(sidecar, dict)
        or sidecar.get("format") != SIDECAR_FORMAT
        or sidecar.get("version") != SIDECAR_VERSION
    ):
        return None, f"{path}: not a {SIDECAR_FORMAT} version {SIDECAR_VERSION} sidecar"
    files = sidecar.get("files")
    if not isinstance(files, dict) or not {"backbone", "head"} <= set(files):
        return None, f"{path}: names no backbone and head graphs"
    missing = [f for f in files.values() if not (path.parent / str(f)).is_file()]
    if missing:
        return None, f"{path}: its graph file(s) {missing} are missing"
    if sidecar.get("checkpoint_sha256") != file_sha256(checkpoint):
        return None, f"{path}: exported from another version of {Path(checkpoint).name}"
    return sidecar, ""


def choose_network(
    checkpoint: str | Path,
    model: DiffDDet,
    refiner: AngleRefiner | None,
    runtime: str = "auto",
) -> TorchNetwork | OrtNetwork:
    """ONNX Runtime when the checkpoint's export is there and usable (``runtime`` "auto" or
    "onnxruntime"), else eager PyTorch; "onnxruntime" that cannot be had is a ValueError."""
    if runtime not in RUNTIMES:
        raise ValueError(f"runtime must be one of {', '.join(RUNTIMES)}, got {runtime!r}")
    if runtime == TORCH or model.pixel_mean.device.type != "cpu":
        return TorchNetwork(model, refiner)
    why = ""
    if not onnxruntime_installed():
        why = "onnxruntime is not installed (pip install sorter-gui[fast])"
        sidecar = None
    else:
        sidecar, why = exported_sidecar(checkpoint)
    if sidecar is not None and (refiner is not None) != ("refiner" in sidecar["files"]):
        sidecar, why = None, "the export and the checkpoint disagree on the angle refiner"
    if sidecar is not None and sidecar.get("num_proposals") != model.cfg.num_proposals:
        sidecar, why = None, "the export was made for another proposal count"
    if sidecar is None:
        if runtime == ONNXRUNTIME:
            raise ValueError(f"runtime onnxruntime for {checkpoint}: {why}")
        log.info("DiffDDet %s runs in eager PyTorch: %s", checkpoint, why)
        return TorchNetwork(model, refiner)
    threads = torch.get_num_threads() or os.cpu_count() or 1
    log.info("DiffDDet %s runs on ONNX Runtime (%d threads)", checkpoint, threads)
    return OrtNetwork(Path(checkpoint).parent, sidecar, threads)
