"""Simulated-camera and synthetic-image rendering speed on one core; prints a markdown table.

    .venv/bin/python benchmarks/render.py [--frames 120] [--samples 20]

Every figure runs the real code path: ``SimCamera.grab`` (free-running clock) on a seeded
12-part table, with the arm's tool moving over the table each frame, and ``synth_sample``.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402

import cv2  # noqa: E402

from sorter_gui.hardware.arm import Pose  # noqa: E402
from sorter_gui.sim import CameraMount, SimCamera, SimWorld, make_scene, synth_sample  # noqa: E402


def camera_fps(width: int, height: int, frames: int, *, mode: str, k1: float = 0.0) -> float:
    world = SimWorld(make_scene(0, 12), mount=CameraMount(k1=k1))
    camera = SimCamera(world, width, height, fps=None)
    camera.open()
    world.tool_marker_visible = mode == "marker"
    parts = list(world.parts)
    camera.grab()  # warm: background, sprites, remap tables
    t0 = time.perf_counter()
    for i in range(frames):
        a = 2 * math.pi * i / frames
        world.set_tool_pose(Pose(220 + 40 * math.cos(a), 40 * math.sin(a), -30.0, 30 * math.sin(a)))
        if mode == "parts change":  # a part leaves and comes back: the table layer is redone
            if i % 2 == 0:
                world.remove_part(parts[i % len(parts)].id)
            else:
                world.add_part(parts[(i - 1) % len(parts)])
        camera.grab()
    took = time.perf_counter() - t0
    camera.close()
    return frames / took


def synth_ms(width: int, height: int, samples: int) -> float:
    t0 = time.perf_counter()
    for seed in range(samples):
        synth_sample(seed, width, height)
    return (time.perf_counter() - t0) / samples * 1000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=120)
    parser.add_argument("--samples", type=int, default=20)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    rows = []
    for w, h in ((640, 512), (1280, 1024), (2448, 2050)):
        rows.append(
            (
                f"{w}x{h}",
                "SimCamera, tool moving",
                f"{camera_fps(w, h, args.frames, mode='tool'):.0f} fps",
            )
        )
    rows.append(
        (
            "1280x1024",
            "SimCamera, tool + calibration marker",
            f"{camera_fps(1280, 1024, args.frames, mode='marker'):.0f} fps",
        )
    )
    rows.append(
        (
            "1280x1024",
            "SimCamera, a part changes every frame",
            f"{camera_fps(1280, 1024, args.frames, mode='parts change'):.0f} fps",
        )
    )
    rows.append(
        (
            "1280x1024",
            "SimCamera, lens distortion k1=-0.1",
            f"{camera_fps(1280, 1024, args.frames, mode='tool', k1=-0.1):.0f} fps",
        )
    )
    for w, h in ((640, 512), (1280, 1024)):
        rows.append(
            (
                f"{w}x{h}",
                "synth_sample (4-14 parts, all effects)",
                f"{synth_ms(w, h, args.samples):.0f} ms/image",
            )
        )
    print("| resolution | what | speed (1 core) |")
    print("|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]} |")


if __name__ == "__main__":
    main()
