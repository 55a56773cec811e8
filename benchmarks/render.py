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
import statistics  # noqa: E402
import time  # noqa: E402

import cv2  # noqa: E402

from sorter_gui.domain.arm import Pose  # noqa: E402
from sorter_gui.sim import CameraMount, SimCamera, SimWorld, make_scene, synth_sample  # noqa: E402


def camera_frame_times(
    width: int, height: int, frames: int, *, mode: str, k1: float = 0.0
) -> list[float]:
    world = SimWorld(make_scene(0, 12), mount=CameraMount(k1=k1))
    camera = SimCamera(world, width, height, fps=None)
    camera.open()
    world.tool_marker_visible = mode == "marker"
    parts = list(world.parts)
    camera.grab()  # warm: background, sprites, remap tables
    times = []
    for i in range(frames):
        t0 = time.perf_counter()
        a = 2 * math.pi * i / frames
        world.set_tool_pose(Pose(220 + 40 * math.cos(a), 40 * math.sin(a), -30.0, 30 * math.sin(a)))
        if mode == "parts change":  # a part leaves and comes back: the table layer is redone
            if i % 2 == 0:
                world.remove_part(parts[i % len(parts)].id)
            else:
                world.add_part(parts[(i - 1) % len(parts)])
        camera.grab()
        times.append(time.perf_counter() - t0)
    camera.close()
    return times


def synth_times(width: int, height: int, samples: int) -> list[float]:
    times = []
    for seed in range(samples):
        t0 = time.perf_counter()
        synth_sample(seed, width, height)
        times.append(time.perf_counter() - t0)
    return times


def stats(times: list[float]) -> tuple[float, float, float]:
    """(median ms, 90th percentile ms, frames/s at the median): medians resist the other
    processes sharing the machine."""
    ordered = sorted(times)
    med = statistics.median(ordered)
    p90 = ordered[min(len(ordered) - 1, int(0.9 * len(ordered)))]
    return med * 1000, p90 * 1000, 1.0 / med


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=120)
    parser.add_argument("--samples", type=int, default=20)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    f = args.frames
    cases = [
        ("640x512", "SimCamera.grab, tool moving", camera_frame_times(640, 512, f, mode="tool")),
        (
            "1280x1024",
            "SimCamera.grab, tool moving",
            camera_frame_times(1280, 1024, f, mode="tool"),
        ),
        (
            "2448x2050",
            "SimCamera.grab, tool moving",
            camera_frame_times(2448, 2050, f, mode="tool"),
        ),
        (
            "1280x1024",
            "SimCamera.grab, tool moving with calibration marker",
            camera_frame_times(1280, 1024, f, mode="marker"),
        ),
        (
            "1280x1024",
            "SimCamera.grab, a part removed/added every frame",
            camera_frame_times(1280, 1024, f, mode="parts change"),
        ),
        (
            "1280x1024",
            "SimCamera.grab, lens distortion k1=-0.1",
            camera_frame_times(1280, 1024, f, mode="tool", k1=-0.1),
        ),
        ("640x512", "synth_sample, 4-14 parts, all effects", synth_times(640, 512, args.samples)),
        (
            "1280x1024",
            "synth_sample, 4-14 parts, all effects",
            synth_times(1280, 1024, args.samples),
        ),
    ]
    print("| resolution | what | median ms | p90 ms | per second (median) |")
    print("|---|---|---:|---:|---:|")
    for res, what, times in cases:
        med, p90, rate = stats(times)
        print(f"| {res} | {what} | {med:.1f} | {p90:.1f} | {rate:.0f} |")


if __name__ == "__main__":
    main()
