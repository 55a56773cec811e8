"""What else ONNX Runtime could run the exported DiffDDet as, against what ships; prints a table.

The shipped graphs (``resources/models/diffddet.*.onnx``) against, on the same inputs, each run
in turn in a shuffled order so all see the same machine load:

- int8 backbone: static QDQ quantisation of every Conv (``onnxruntime.quantization``, weights
  int8 per channel, activations uint8, MinMax ranges, reduced range for AVX2), calibrated on
  frames of the synthetic VALIDATION sets (``val_any640`` seed 401, ``val_paper640`` seed 402,
  as ``resources/models/MODEL_CARD.md``), never the test set;
- int8 head: dynamic quantisation of its MatMul and Gemm weights;
- session options: threads spinning between ops; denormals as zero; the parallel executor.

For each: p50 ms per run and how far its outputs are from the shipped graph's (the head's box
outputs in pixels). The head runs on a validation frame's features and the detector's own
starting proposals (1 step, seed 0).

    .venv/bin/python benchmarks/ort_variants.py [--runs 12] [--calibration 32] [--threads 2]

Needs onnxruntime and onnx (the ``fast`` and ``export`` extras).
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort
import torch
from onnxruntime.quantization import (
    CalibrationDataReader,
    CalibrationMethod,
    QuantFormat,
    QuantType,
    quantize_dynamic,
    quantize_static,
)
from onnxruntime.quantization.shape_inference import quant_pre_process

from sorter_gui import shipped
from sorter_gui.sim.testset import make_test_set, testset_dir
from sorter_gui.vision.diffddet.checkpoint import load_model
from sorter_gui.vision.diffddet.detector import letterboxed
from sorter_gui.vision.diffddet.onnx_export import FEATURES

#: the model card's validation sets: (seed, angles)
VALIDATION = ((401, "any"), (402, "paper"))


def validation_frames(count: int, width: int, height: int) -> list[np.ndarray]:
    """``count`` letterboxed network inputs (1, H, W, 3), half from each validation set."""
    out = []
    for seed, angles in VALIDATION:
        folder = testset_dir(120, seed, 640, 512, angles=angles)
        data = make_test_set(folder, images=120, seed=seed, width=640, height=512, angles=angles)
        for entry in data.images[: count // len(VALIDATION)]:
            out.append(letterboxed(data.read_image(entry), width, height)[0][None])
    return out


def options(threads: int, **entries: str) -> ort.SessionOptions:
    """The shipped runtime's session options (runtime.OrtNetwork), with ``entries`` on top."""
    o = ort.SessionOptions()
    o.intra_op_num_threads = threads
    o.inter_op_num_threads = 1
    o.log_severity_level = 3
    o.add_session_config_entry("session.intra_op.allow_spinning", "0")
    for key, value in entries.items():
        if key == "parallel":
            o.execution_mode = ort.ExecutionMode.ORT_PARALLEL
            o.inter_op_num_threads = threads
            o.intra_op_num_threads = 1
        else:
            o.add_session_config_entry(key, value)
    return o


def quantised_backbone(src: Path, out: Path, frames: list[np.ndarray]) -> Path:
    class Frames(CalibrationDataReader):
        def __init__(self) -> None:
            self.left = iter(frames)

        def get_next(self) -> dict[str, np.ndarray] | None:
            frame = next(self.left, None)
            return None if frame is None else {"image": frame}

    pre = out.with_suffix(".pre.onnx")
    quant_pre_process(str(src), str(pre), skip_symbolic_shape=True)
    quantize_static(
        str(pre), str(out), Frames(), quant_format=QuantFormat.QDQ, per_channel=True,
        activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8, reduce_range=True,
        op_types_to_quantize=["Conv"], calibrate_method=CalibrationMethod.MinMax,
    )  # fmt: skip
    return out


def quantised_head(src: Path, out: Path) -> Path:
    pre = out.with_suffix(".pre.onnx")
    quant_pre_process(str(src), str(pre), skip_symbolic_shape=True)
    quantize_dynamic(
        str(pre), str(out), weight_type=QuantType.QInt8, op_types_to_quantize=["MatMul", "Gemm"]
    )
    return out


def timed(runs: dict[str, Callable[[], Any]], reps: int) -> dict[str, float]:
    """p50 ms of each, the order shuffled every round."""
    for run in runs.values():
        run()
    seconds: dict[str, list[float]] = {k: [] for k in runs}
    order = list(runs)
    shuffle = random.Random(0).shuffle
    for _ in range(reps):
        shuffle(order)
        for name in order:
            start = time.perf_counter()
            runs[name]()
            seconds[name].append(time.perf_counter() - start)
    return {k: 1000 * statistics.median(v) for k, v in seconds.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, default=shipped.model_file())
    ap.add_argument("--runs", type=int, default=12, help="timed runs of each variant")
    ap.add_argument("--calibration", type=int, default=32, help="validation frames to calibrate")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    model, _ = load_model(args.model)
    cfg = model.cfg
    folder, stem = args.model.parent, args.model.stem
    backbone, head = folder / f"{stem}.backbone.onnx", folder / f"{stem}.head.onnx"
    if not backbone.is_file() or not head.is_file():
        print(f"{args.model}: no export beside it (sorter-train export)", file=sys.stderr)
        return 2
    frames = validation_frames(args.calibration + 2, cfg.input_width, cfg.input_height)
    frame = frames.pop()  # timed and compared on, not calibrated on
    load0 = os.getloadavg()[0]
    tmp = Path(tempfile.mkdtemp(prefix="ort-variants-"))
    int8_backbone = quantised_backbone(backbone, tmp / "backbone.int8.onnx", frames)
    int8_head = quantised_head(head, tmp / "head.int8.onnx")

    def session(path: Path, **entries: str) -> ort.InferenceSession:
        return ort.InferenceSession(
            str(path), options(args.threads, **entries), providers=["CPUExecutionProvider"]
        )

    spin = {"session.intra_op.allow_spinning": "1"}
    daz = {"session.set_denormal_as_zero": "1"}
    backbones = {
        "shipped": session(backbone),
        "int8 static QDQ (Conv)": session(int8_backbone),
        "threads spinning": session(backbone, **spin),
        "denormals as zero": session(backbone, **daz),
        "parallel executor": session(backbone, parallel="1"),
    }
    feed = {"image": frame}
    feats = backbones["shipped"].run(None, feed)
    head_feed: dict[str, np.ndarray] = dict(zip(FEATURES, feats, strict=True))
    size = torch.tensor([cfg.input_width, cfg.input_height] * 2, dtype=torch.float32)
    noise = torch.randn(cfg.num_proposals, 4, generator=torch.Generator().manual_seed(0))
    head_feed["boxes"] = model._norm_to_px(model.diffusion.boxes_from_signal(noise), size)[None]
    head_feed["boxes"] = head_feed["boxes"].numpy()
    head_feed["t"] = np.array([cfg.timesteps - 1], dtype=np.int64)
    heads = {
        "shipped": session(head),
        "int8 dynamic (MatMul, Gemm)": session(int8_head),
        "threads spinning": session(head, **spin),
        "denormals as zero": session(head, **daz),
        "parallel executor": session(head, parallel="1"),
    }
    rows = []
    for graph, sessions, inputs in (("backbone", backbones, feed), ("head", heads, head_feed)):
        ref = sessions["shipped"].run(None, inputs)
        runs = {k: (lambda s=s, i=inputs: s.run(None, i)) for k, s in sessions.items()}
        ms = timed(runs, args.runs)
        for name, s in sessions.items():
            out = s.run(None, inputs)
            err = max(float(np.abs(a - b).max()) for a, b in zip(out, ref, strict=True))
            if graph == "head":
                err = float(np.abs(out[1] - ref[1]).max())  # the boxes, px
            rows.append((graph, name, ms[name], ms["shipped"] / ms[name], err))
    print(
        f"ONNX Runtime {ort.__version__}, {args.threads} threads, {cfg.num_proposals} proposals, "
        f"{args.runs} runs each; load average {load0:.2f} at the start, "
        f"{os.getloadavg()[0]:.2f} at the end\n"
    )
    print("| graph | variant | p50 ms | speed vs shipped | max output error |")
    print("|---|---|---:|---:|---:|")
    for graph, name, p50, ratio, err in rows:
        unit = " px (boxes)" if graph == "head" else ""
        print(f"| {graph} | {name} | {p50:.1f} | {ratio:.2f}x | {err:.4g}{unit} |")
    return 0


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "2")
    sys.exit(main())
