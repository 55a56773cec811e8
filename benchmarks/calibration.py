"""Calibration accuracy on the simulated cell, whose pixel → table mapping is known exactly.

For each number of points and each click noise, the arm positions are a grid over the camera's
view (10 % in from its edges), the clicks are the true pixels plus Gaussian noise, and the fit
(``fit_planar``, the code the CLI and the dialog use) is compared with the true mapping at 1,353
pixels all over the image ("whole view"). Prints markdown tables.

    .venv/bin/python benchmarks/calibration.py [--trials 100]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from sorter_gui.calibration.fit import fit_planar
from sorter_gui.calibration.lens import calibrate_from_corners, checkerboard_object_points
from sorter_gui.calibration.mapping import PlanarMapping
from sorter_gui.calibration.marker import find_marker
from sorter_gui.domain.arm import MoveMode, Pose
from sorter_gui.sim import CameraMount, SimArm, SimCamera, SimWorld, make_scene
from sorter_gui.sim.scene_render import TOOL_MARKER_RADIUS_MM

LAYOUTS = {4: (2, 2), 5: (2, 2), 6: (3, 2), 9: (3, 3), 12: (4, 3), 16: (4, 4), 25: (5, 5)}
NOISES_PX = (0.0, 0.25, 0.5, 1.0, 2.0)
MOUNTS = {
    "sim default (1.6° turn, slight tilt)": CameraMount(),
    "turned 35°, tilted 4e-4/mm": CameraMount(rotation_deg=35.0, tilt_per_mm=(4e-4, -3e-4)),
}


def arm_points(mapping: PlanarMapping, w: int, h: int, n: int) -> np.ndarray:
    cols, rows = LAYOUTS[n]
    uu, vv = np.meshgrid(np.linspace(0.1 * w, 0.9 * w, cols), np.linspace(0.1 * h, 0.9 * h, rows))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    if n == 5:
        px = np.vstack([px, [[w / 2, h / 2]]])
    return mapping.pixel_to_table(px)


def view_pixels(w: int, h: int) -> np.ndarray:
    uu, vv = np.meshgrid(np.linspace(0, w, 41), np.linspace(0, h, 33))
    return np.column_stack([uu.ravel(), vv.ravel()])


def rms(values: np.ndarray) -> float:
    return math.sqrt(float(np.mean(np.asarray(values) ** 2)))


def accuracy_table(camera: SimCamera, trials: int, model: str = "homography") -> str:
    true = camera.mapping()
    grid = view_pixels(camera.width, camera.height)
    truth_xy = true.pixel_to_table(grid)
    rng = np.random.default_rng(0)
    header = "| points | " + " | ".join(f"noise {n:g} px" for n in NOISES_PX) + " |"
    lines = [header, "|---:|" + "---:|" * len(NOISES_PX)]
    for n in LAYOUTS:
        if model == "affine" and n < 3:
            continue
        arm = arm_points(true, camera.width, camera.height, n)
        ideal = true.table_to_pixel(arm)
        cells = []
        for noise in NOISES_PX:
            rmss, maxes = [], []
            for _ in range(trials if noise > 0 else 1):
                clicks = ideal + rng.normal(0, noise, ideal.shape)
                fit = fit_planar(clicks, arm, model=model, ransac_threshold_mm=10.0)
                err = np.linalg.norm(fit.mapping.pixel_to_table(grid) - truth_xy, axis=1)
                rmss.append(rms(err))
                maxes.append(float(err.max()))
            cells.append(f"{np.mean(rmss):.3f} / {np.percentile(maxes, 95):.2f}")
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def held_out_table(trials: int) -> str:
    lines = [
        "| mounting | model | fit RMS | leave-one-out RMS | whole-view RMS | whole-view max |",
        "|---|---|---:|---:|---:|---:|",
    ]
    rng = np.random.default_rng(1)
    for name, mount in MOUNTS.items():
        camera = SimCamera(SimWorld(mount=mount))
        true = camera.mapping()
        grid = view_pixels(camera.width, camera.height)
        arm = arm_points(true, camera.width, camera.height, 9)
        ideal = true.table_to_pixel(arm)
        for model in ("homography", "affine"):
            fit_rms, loo, whole, worst = [], [], [], []
            for _ in range(trials):
                clicks = ideal + rng.normal(0, 0.5, ideal.shape)
                fit = fit_planar(clicks, arm, model=model, ransac_threshold_mm=10.0)
                err = np.linalg.norm(
                    fit.mapping.pixel_to_table(grid) - true.pixel_to_table(grid), axis=1
                )
                fit_rms.append(fit.rms_mm)
                loo.append(fit.loo_rms_mm)
                whole.append(rms(err))
                worst.append(float(err.max()))
            lines.append(
                f"| {name} | {model} | {np.mean(fit_rms):.3f} | {np.mean(loo):.3f} | "
                f"{np.mean(whole):.3f} | {np.mean(worst):.3f} |"
            )
    return "\n".join(lines)


def marker_table() -> str:
    world = SimWorld(make_scene(2, 10))
    camera = SimCamera(world, fps=None)
    arm = SimArm(world, time_scale=0.001)
    true = camera.mapping()
    radius = TOOL_MARKER_RADIUS_MM * camera.geometry.scale_px_per_mm
    rng = np.random.default_rng(2)
    errors, times_hint, times_blind, found = [], [], [], 0
    pixels, arm_xy = [], []
    targets = arm_points(true, camera.width, camera.height, 25)
    with arm:
        world.tool_marker_visible = True
        for x, y in targets:
            arm.move_to(Pose(float(x), float(y), 0.0, float(rng.uniform(-90, 90))), MoveMode.JUMP)
            image = camera.render()
            t0 = time.perf_counter()
            hit = find_marker(image, radius)
            times_hint.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            find_marker(image)
            times_blind.append(time.perf_counter() - t0)
            if hit is None:
                continue
            found += 1
            expected = true.table_to_pixel([[x, y]])[0]
            errors.append(math.hypot(hit.u - expected[0], hit.v - expected[1]))
            pose = arm.pose()
            pixels.append((hit.u, hit.v))
            arm_xy.append((pose.x, pose.y))
    nine = [i for i, (c, r) in enumerate(np.ndindex(5, 5)) if c % 2 == 0 and r % 2 == 0]
    grid = view_pixels(camera.width, camera.height)
    fit = fit_planar(np.asarray(pixels)[nine], np.asarray(arm_xy)[nine])
    err = np.linalg.norm(fit.mapping.pixel_to_table(grid) - true.pixel_to_table(grid), axis=1)
    return "\n".join(
        [
            "| tool positions | found | error mean px | error max px | "
            "time (size known) ms | time (size unknown) ms | 9-point auto fit: whole-view RMS / "
            "max mm |",
            "|---:|---:|---:|---:|---:|---:|---:|",
            f"| {len(targets)} | {found} | {np.mean(errors):.2f} | {np.max(errors):.2f} | "
            f"{1e3 * np.median(times_hint):.0f} | {1e3 * np.median(times_blind):.0f} | "
            f"{rms(err):.3f} / {err.max():.3f} |",
        ]
    )


def lens_table(trials: int) -> str:
    """A distorting lens (the sim's radial model): planar fit alone against a fit after the
    correction from checkerboard corners (9 views, 0.1 px corner noise)."""
    import cv2

    world = SimWorld(mount=CameraMount(k1=-0.12, k2=0.03))
    camera = SimCamera(world)
    geometry = camera.geometry
    true = camera.mapping()
    rng = np.random.default_rng(4)
    pattern, square = (9, 6), 25.0
    obj = checkerboard_object_points(pattern, square)
    views = []
    for cx, cy in [(0, 0), (-170, -130), (170, -130), (-170, 130), (170, 130), (0, -140),
                   (0, 140), (-190, 0), (190, 0)]:  # fmt: skip
        rvec, tvec = rng.uniform(-0.2, 0.2, 3), np.array([cx - 100.0, cy - 62.5, 700.0])
        pts, _ = cv2.projectPoints(obj, rvec, tvec, geometry.camera_matrix, geometry.dist_coeffs)
        views.append(pts.reshape(-1, 2) + rng.normal(0, 0.1, (len(obj), 2)))
    lens = calibrate_from_corners(views, pattern, square, (camera.width, camera.height))
    grid = view_pixels(camera.width, camera.height)
    truth_xy = true.pixel_to_table(grid)
    lines = [
        f"Lens k1 -0.12, k2 0.03; checkerboard fit reprojection RMS {lens.rms_px:.3f} px.\n",
        "| points (0.5 px noise) | without lens correction: RMS / max mm | "
        "with lens correction: RMS / max mm |",
        "|---:|---:|---:|",
    ]
    for n in (9, 16, 25):
        arm = arm_points(true, camera.width, camera.height, n)
        ideal = true.table_to_pixel(arm)
        cells = []
        for use in (None, lens):
            rmss, maxes = [], []
            for _ in range(trials):
                clicks = ideal + rng.normal(0, 0.5, ideal.shape)
                fit = fit_planar(clicks, arm, lens=use, ransac_threshold_mm=20.0)
                err = np.linalg.norm(fit.mapping.pixel_to_table(grid) - truth_xy, axis=1)
                rmss.append(rms(err))
                maxes.append(float(err.max()))
            cells.append(f"{np.mean(rmss):.3f} / {np.mean(maxes):.2f}")
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def fit_time_ms(camera: SimCamera, n: int, repeats: int = 200) -> float:
    true = camera.mapping()
    arm = arm_points(true, camera.width, camera.height, n)
    clicks = true.table_to_pixel(arm) + np.random.default_rng(3).normal(0, 0.5, (len(arm), 2))
    t0 = time.perf_counter()
    for _ in range(repeats):
        fit_planar(clicks, arm)
    return 1e3 * (time.perf_counter() - t0) / repeats


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=100, help="noisy trials per cell")
    args = parser.parse_args()
    camera = SimCamera(SimWorld())
    scale = camera.geometry.scale_px_per_mm
    print(
        f"Simulated camera {camera.width}x{camera.height}, {scale:.2f} px/mm "
        f"({1 / scale:.3f} mm/px); {args.trials} trials per noisy cell.\n"
    )
    print("### Homography: whole-view error, mean RMS / 95th-percentile max (mm)\n")
    print(accuracy_table(camera, args.trials))
    print("\n### Affine: whole-view error, mean RMS / 95th-percentile max (mm)\n")
    print(accuracy_table(camera, args.trials, model="affine"))
    print("\n### 9 points, 0.5 px click noise: reported errors against the true error (mm)\n")
    print(held_out_table(args.trials))
    print("\n### Lens distortion: whole-view error (mean RMS / mean max)\n")
    print(lens_table(max(10, args.trials // 5)))
    print("\n### Automatic marker detection on rendered frames\n")
    print(marker_table())
    print(
        f"\nFit time (homography with RANSAC and leave-one-out): 9 points "
        f"{fit_time_ms(camera, 9):.2f} ms, 25 points {fit_time_ms(camera, 25):.2f} ms."
    )


if __name__ == "__main__":
    main()
