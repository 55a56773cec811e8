"""Export a DiffDDet checkpoint's network to ONNX, beside the checkpoint.

Three graphs, each taking what the numpy/PyTorch code around it hands over:

- ``NAME.backbone.onnx``: the letterboxed frame as it is, uint8 BGR (B, H, W, 3) at the
  network input size (the float conversion, layout change and normalisation are in the graph)
  → FPN features p2..p5.
- ``NAME.head.onnx``: the features of one image, the proposals (1, N, 4) xyxy px (N the
  model's ``num_proposals``, fixed in the graph) and the time step (1,) → the last stage's
  class logits, boxes, direction logits and angle vectors. The proposals carry the noise, so
  the noise and the step count are the caller's (``DiffDDet.sample``): box renewal, the DDIM
  step, ensembling and NMS stay in PyTorch.
- ``NAME.refiner.onnx`` (when the checkpoint carries an angle refiner): its turned crops,
  uint8 BGR (N, S, S, 3) → residual angle vectors (N, 2). The crops are cut in numpy (OpenCV).

``NAME.onnx.json`` (the sidecar) records the files, the checkpoint's SHA-256 (an export whose
checkpoint has changed since is not used), its model config and catalogue.

    sorter-train export --format onnx MODEL.pt
"""

from __future__ import annotations

import hashlib
import json
import logging
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
from torch import nn

from sorter_gui import cli_common
from sorter_gui.fileio import atomic_write_json, read_text
from sorter_gui.vision.angle_refiner import AngleRefiner
from sorter_gui.vision.diffddet.checkpoint import (
    CheckpointError,
    catalogue_of,
    load_model,
    load_refiner,
)
from sorter_gui.vision.diffddet.model import DiffDDet

SIDECAR_FORMAT = "sorter_gui.diffddet.onnx"
SIDECAR_VERSION = 1
#: torchvision's roi_align(aligned=True) needs ONNX RoiAlign's half_pixel mode (opset 16)
OPSET = 17
FEATURES = ("p2", "p3", "p4", "p5")


def sidecar_path(checkpoint: str | Path) -> Path:
    p = Path(checkpoint)
    return p.with_name(f"{p.stem}.onnx.json")


def file_sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class BackboneGraph(nn.Module):
    def __init__(self, model: DiffDDet) -> None:
        super().__init__()
        self.model = model

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, ...]:
        return tuple(self.model.features(image.permute(0, 3, 1, 2).float()))


class HeadGraph(nn.Module):
    def __init__(self, model: DiffDDet) -> None:
        super().__init__()
        self.model = model

    def forward(
        self,
        p2: torch.Tensor,
        p3: torch.Tensor,
        p4: torch.Tensor,
        p5: torch.Tensor,
        boxes: torch.Tensor,
        t: torch.Tensor,
    ) -> tuple[torch.Tensor, ...]:
        out = self.model.last_stage([p2, p3, p4, p5], boxes, t)
        return tuple(
            v for v in (out.logits, out.boxes, out.directions, out.angles) if v is not None
        )


def head_outputs(model: DiffDDet) -> list[str]:
    names = ["logits", "boxes"]
    if model.cfg.has_direction_head:
        names.append("directions")
        if model.cfg.angle_head:
            names.append("angles")
    return names


class RefinerGraph(nn.Module):
    def __init__(self, refiner: AngleRefiner) -> None:
        super().__init__()
        self.refiner = refiner

    def forward(self, crops: torch.Tensor) -> torch.Tensor:
        return self.refiner(crops.permute(0, 3, 1, 2).float())


def _export(module: nn.Module, args: tuple, path: Path, inputs: list[str], outputs: list[str],
            dynamic: dict[str, dict[int, str]]) -> None:  # fmt: skip
    with warnings.catch_warnings():
        # the TorchScript exporter's deprecation notice and its tracer's remarks on the
        # pooler's per-level shapes (which the graph keeps dynamic)
        warnings.simplefilter("ignore")
        torch.onnx.export(
            module.eval(),
            args,
            str(path),
            input_names=inputs,
            output_names=outputs,
            dynamic_axes=dynamic,
            opset_version=OPSET,
            dynamo=False,
        )


@torch.no_grad()
def export_onnx(checkpoint: str | Path) -> Path:
    """Write the checkpoint's graphs and sidecar beside it; returns the sidecar's path.
    Bad checkpoints raise ``CheckpointError``."""
    src = Path(checkpoint)
    model, payload = load_model(src)
    refiner = load_refiner(payload, src)
    cfg = model.cfg
    stem = src.stem
    files = {"backbone": f"{stem}.backbone.onnx", "head": f"{stem}.head.onnx"}
    image = torch.zeros(1, cfg.input_height, cfg.input_width, 3, dtype=torch.uint8)
    _export(
        BackboneGraph(model),
        (image,),
        src.with_name(files["backbone"]),
        ["image"],
        list(FEATURES),
        {"image": {0: "batch"}, **{f: {0: "batch"} for f in FEATURES}},
    )
    feats = model.features(image.permute(0, 3, 1, 2).float())
    # proposals spread over every FPN level, so the traced pooler pools on each
    n = cfg.num_proposals
    side = torch.linspace(8.0, float(min(cfg.input_width, cfg.input_height)), n)
    boxes = torch.stack([torch.zeros(n), torch.zeros(n), side, side], dim=1)[None]
    outputs = head_outputs(model)
    _export(
        HeadGraph(model),
        (*feats, boxes, torch.full((1,), cfg.timesteps - 1, dtype=torch.int64)),
        src.with_name(files["head"]),
        [*FEATURES, "boxes", "t"],
        [f"out_{o}" for o in outputs],  # "out_": an output may not share an input's name
        {},  # the proposal count is fixed: attention's reshapes are traced with it
    )
    if refiner is not None:
        files["refiner"] = f"{stem}.refiner.onnx"
        crop = refiner.cfg.crop
        _export(
            RefinerGraph(refiner),
            (torch.zeros(2, crop, crop, 3, dtype=torch.uint8),),
            src.with_name(files["refiner"]),
            ["crops"],
            ["vectors"],
            {"crops": {0: "crops"}, "vectors": {0: "crops"}},
        )
    sidecar: dict[str, Any] = {
        "format": SIDECAR_FORMAT,
        "version": SIDECAR_VERSION,
        "checkpoint": src.name,
        "checkpoint_sha256": file_sha256(src),
        "opset": OPSET,
        "files": files,
        "head_outputs": outputs,
        "num_proposals": n,
        "model_config": cfg.model_dump(mode="json"),
        "catalogue": catalogue_of(payload, src).to_dict(),
        "torch": torch.__version__,
    }
    return atomic_write_json(sidecar_path(src), sidecar)


def main(argv: Sequence[str] | None = None, prog: str = "sorter-train export") -> int:
    """``sorter-train export --format onnx MODEL.pt``: the graphs and sidecar beside MODEL."""
    ap = cli_common.make_parser(
        prog, "Export a DiffDDet checkpoint's network for an inference runtime, beside it."
    )
    ap.add_argument("model", type=Path, help="the DiffDDet checkpoint (.pt)")
    ap.add_argument(
        "--format", choices=("onnx",), default="onnx", help="what to write (ONNX, for onnxruntime)"
    )
    args = ap.parse_args(argv)
    try:
        cli_common.start_logging(args, prog, logging.INFO)
        path = export_onnx(args.model)
    except (cli_common.UsageError, CheckpointError) as exc:
        return cli_common.fail(prog, exc)
    except torch.onnx.OnnxExporterError as exc:
        return cli_common.fail(prog, f"{exc} (pip install sorter-gui[export])")
    files = json.loads(read_text(path, "the export sidecar"))["files"]
    print(f"wrote {path} and {', '.join(files.values())}")
    return 0
