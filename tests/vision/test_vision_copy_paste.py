"""Copy-paste synthesis on a hand-drawn dataset: masks, pasted labels, occlusion, determinism
and bad input."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from paste_fixtures import (
    BLUE,
    HEIGHT,
    PARTS,
    RED,
    WIDTH,
    axial_gap,
    draw,
    mask_angle,
    table,
    write_dataset,
)

from sorter_gui.vision.copy_paste import CopyPasteOptions, write_paste_dataset
from sorter_gui.vision.cutouts import Cutout, cut_dataset, foreground_mask, mask_axis
from sorter_gui.vision.dataset import CocoDataset, DatasetError, write_image
from sorter_gui.vision.dataset_cli import main as dataset_main
from sorter_gui.vision.paste_scene import PasteOptions, Table, paste_table, turned
from sorter_gui.vision.photometric import CameraLook

PLAIN = CopyPasteOptions(photometric=None)


def box_iou(a, b) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


def xywh(box) -> tuple[float, float, float, float]:
    return (box[0], box[1], box[2] - box[0], box[3] - box[1])


def xyxy(bbox) -> tuple[float, float, float, float]:
    x, y, w, h = bbox
    return (x, y, x + w, y + h)


def test_the_mask_covers_the_part_and_not_the_table_around_it():
    image, parts = draw(0)
    for part in parts:
        mask, (x0, y0, x1, y1), method = foreground_mask(image, part.box_xyxy)
        truth = part.mask[y0:y1, x0:x1]
        hit = float((mask & truth).sum())
        assert method == "grabcut"
        assert hit / truth.sum() > 0.9, "most of the part is in its mask"
        assert hit / mask.sum() > 0.9, "little of the table inside the box is"


def test_an_elongated_mask_gives_the_part_axis_and_a_round_one_none():
    _, parts = draw(0)
    pin, washer, other_pin = parts
    assert axial_gap(mask_axis(pin.mask), 30.0) < 3.0
    assert axial_gap(mask_axis(other_pin.mask), 120.0) < 3.0
    assert mask_axis(washer.mask) is None


def test_cut_dataset_cuts_every_whole_part_with_its_axis(tmp_path):
    dataset = write_dataset(tmp_path / "photos")
    report = cut_dataset(dataset)
    assert len(report.cutouts) == 9 and report.skipped == 0
    pins = [c for c in report.cutouts if c.category == 0]
    assert all(c.angle is not None for c in pins)
    assert all(c.angle is None for c in report.cutouts if c.category == 1)
    assert {round(c.angle) % 180 for c in pins} <= {29, 30, 31, 119, 120, 121}
    for image_id, covered in report.part_masks.items():
        for ann in dataset.annotations_for(image_id):
            x0, y0, x1, y1 = (int(v) for v in ann.box_xyxy)
            assert covered[y0:y1, x0:x1].all(), "the whole box is taken out of the background"


def test_parts_at_the_edge_and_on_blank_patches_are_not_cut(tmp_path):
    image, parts = draw(0)
    image[100:120, 130:150] = 150  # a blank patch
    write_image(tmp_path / "photo.png", image)
    labels = [{"category": p.category, "bbox": xywh(p.box_xyxy)} for p in parts]
    labels += [
        {"category": 1, "bbox": (0.0, 10.0, 12.0, 12.0)},  # cut by the image's left edge
        {"category": 1, "bbox": (130.0, 100.0, 20.0, 20.0)},  # a label on nothing
    ]
    dataset = CocoDataset(root=tmp_path, categories=PARTS)
    dataset.add_image("photo.png", WIDTH, HEIGHT, labels)
    report = cut_dataset(dataset)
    assert len(report.cutouts) == 3 and report.skipped == 2
    assert report.part_masks[1][10:22, 0:12].all(), "a part left out is still taken out"


def _disc_cutout(category: int, radius: int, colour: tuple[int, int, int]) -> Cutout:
    size = 2 * radius + 1
    alpha = np.zeros((size, size), np.float32)
    cv2.circle(alpha, (radius, radius), radius, 1.0, -1)
    pixels = np.zeros((size, size, 3), np.uint8)
    pixels[:] = colour
    return Cutout(category, pixels, alpha, None, "grabcut")


def test_a_paste_is_labelled_by_the_pixels_it_lands_on():
    _, parts = draw(0)
    image = draw(0)[0]
    x0, y0, x1, y1 = (int(v) for v in parts[0].box_xyxy)
    mask = parts[0].mask[y0:y1, x0:x1]
    pin = Cutout(0, image[y0:y1, x0:x1].copy(), mask.astype(np.float32), 30.0, "grabcut")
    options = PasteOptions(shadow=False, flip=True, min_visible=0.6)
    background = np.full((HEIGHT, WIDTH, 3), 150, np.uint8)
    for seed in range(12):
        rng = np.random.default_rng(seed)
        out, labels = paste_table(background, [pin], 1, rng, options)
        changed = np.abs(out.astype(int) - 150).max(axis=2) > 40
        if not labels:  # mostly off the image: dropped, and then little of it is in view
            assert changed.sum() <= 0.3 * mask.sum() * 1.33**2 + 2
            continue
        (label,) = labels
        ys, xs = np.nonzero(changed)
        drawn = (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)
        assert box_iou(xyxy(label.bbox), drawn) > 0.85
        assert label.angle is not None
        if label.visible > 0.95:
            assert axial_gap(label.angle, mask_angle(changed)) < 4.0


def test_a_placement_hiding_most_of_a_labelled_part_is_refused():
    small = _disc_cutout(0, 10, RED)
    cover = Cutout(-1, np.zeros((30, 30, 3), np.uint8), np.ones((30, 30), np.float32), None, "x")
    table = Table(WIDTH, HEIGHT, min_visible=0.6)
    assert table.try_lay(turned(small, 0.0, 1.0, (50.0, 50.0)))
    # a square over the disc's middle hides nearly all of it: refused
    assert not table.try_lay(turned(cover, 0.0, 1.0, (50.0, 50.0)))
    # one overlapping its right edge hides about a fifth: laid, and the disc stays labelled
    assert table.try_lay(turned(cover, 0.0, 1.0, (50.0 + 10 + 15 - 5, 50.0)))
    labels = table.labels()
    assert len(labels) == 1
    (label,) = labels
    assert 0.6 <= label.visible < 0.95
    x, _y, w, h = label.bbox
    assert x == pytest.approx(40, abs=1) and x + w == pytest.approx(55, abs=1)
    assert h == pytest.approx(21, abs=1), "the visible extent: full height, cut width"


def test_a_part_mostly_outside_the_image_is_not_labelled_and_one_half_in_is():
    table = Table(WIDTH, HEIGHT, min_visible=0.6)
    assert table.try_lay(turned(_disc_cutout(1, 10, BLUE), 0.0, 1.0, (60.0, 2.0)))
    assert table.try_lay(turned(_disc_cutout(1, 10, BLUE), 0.0, 1.0, (-5.0, 60.0)))
    assert table.try_lay(turned(_disc_cutout(1, 10, BLUE), 0.0, 1.0, (100.0, 60.0)))
    half_in, whole = table.labels()
    assert xyxy(half_in.bbox)[1] == 0.0 and xyxy(half_in.bbox)[3] == pytest.approx(13, abs=1)
    assert xyxy(whole.bbox)[0] == pytest.approx(90, abs=1)


def test_the_written_set_is_a_valid_dataset_of_the_sources_parts(tmp_path):
    write_dataset(tmp_path / "photos")
    made = write_paste_dataset(tmp_path / "photos", tmp_path / "pasted", 4, seed=3)
    loaded = CocoDataset.load(tmp_path / "pasted")  # validates, files included
    assert loaded.categories == PARTS
    assert len(loaded.images) == 4 and len(loaded.annotations) == len(made.annotations) > 4
    assert all(e.file_name.endswith(".jpg") for e in loaded.images)
    assert {a.category for a in loaded.annotations} == {0, 1}
    # pins carry an angle (their mask's long axis), washers none
    assert all(a.angle is not None for a in loaded.annotations if a.category == 0)
    assert all(a.angle is None and a.direction is None for a in loaded.annotations if a.category)
    assert loaded.info["cutouts"] == 9 and loaded.info["photometric"] is True


def test_the_same_seed_writes_the_same_files_and_another_seed_others(tmp_path):
    write_dataset(tmp_path / "photos")
    for name, seed in (("a", 5), ("b", 5), ("c", 6)):
        write_paste_dataset(tmp_path / "photos", tmp_path / name, 3, seed=seed)
    a, b, c = (json.loads((tmp_path / n / "annotations.json").read_text()) for n in "abc")
    assert a["annotations"] == b["annotations"] and a["annotations"] != c["annotations"]
    for entry in a["images"]:
        name = entry["file_name"]
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


def test_without_photometric_variation_the_images_are_lossless(tmp_path):
    write_dataset(tmp_path / "photos")
    made = write_paste_dataset(tmp_path / "photos", tmp_path / "plain", 2, seed=1, options=PLAIN)
    assert all(e.file_name.endswith(".png") for e in made.images)
    assert made.info["photometric"] is False


def test_the_camera_look_changes_pixels_not_geometry():
    image = table(0)
    rng = np.random.default_rng(0)
    look = CameraLook.draw(rng)
    out = look.apply(image, rng)
    assert out.shape == image.shape and out.dtype == np.uint8
    assert np.abs(out.astype(int) - image.astype(int)).mean() > 1.0
    assert 55 <= look.jpeg_quality <= 95


def test_empty_table_frames_are_used_when_given(tmp_path):
    write_dataset(tmp_path / "photos")
    frames = tmp_path / "frames"
    frames.mkdir()
    cv2.imwrite(str(frames / "empty.png"), np.full((100, 120, 3), 90, np.uint8))
    made = write_paste_dataset(
        tmp_path / "photos", tmp_path / "on_frames", 2, seed=1, backgrounds=frames, options=PLAIN
    )
    assert {(e.width, e.height) for e in made.images} <= {(120, 100), (100, 120)}
    assert made.info["background_count"] == 1


def test_a_missing_or_corrupt_dataset_is_refused_by_name(tmp_path):
    with pytest.raises(DatasetError, match="nowhere"):
        write_paste_dataset(tmp_path / "nowhere", tmp_path / "out", 1)
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "annotations.json").write_text("{not json")
    with pytest.raises(DatasetError, match="not valid JSON"):
        write_paste_dataset(broken, tmp_path / "out", 1)
    write_dataset(tmp_path / "photos")
    (tmp_path / "photos" / "photo_1.png").write_bytes(b"not a png")
    with pytest.raises(DatasetError, match=r"photo_1\.png: cannot be read as an image"):
        write_paste_dataset(tmp_path / "photos", tmp_path / "out", 1)
    assert not (tmp_path / "out" / "annotations.json").exists()


def test_bad_backgrounds_and_nothing_to_cut_are_refused(tmp_path):
    write_dataset(tmp_path / "photos")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match="holds no image files"):
        write_paste_dataset(tmp_path / "photos", tmp_path / "o", 1, backgrounds=tmp_path / "empty")
    edge = CocoDataset(root=tmp_path / "photos", categories=PARTS)
    edge.add_image("photo_0.png", WIDTH, HEIGHT, [{"category": 0, "bbox": (0, 0, 30, 20)}])
    with pytest.raises(DatasetError, match="none of its 1 labelled parts could be cut out"):
        write_paste_dataset(edge, tmp_path / "o", 1)


def test_sorter_dataset_paste_writes_a_set_and_names_a_bad_source(tmp_path, capsys):
    write_dataset(tmp_path / "photos")
    out = tmp_path / "pasted"
    argv = ["paste", str(tmp_path / "photos"), "--out", str(out), "--images", "2", "--seed", "4"]
    assert dataset_main([*argv, "--no-strangers", "--no-photometric"]) == 0
    assert "wrote 2 images" in capsys.readouterr().out
    assert len(CocoDataset.load(out).images) == 2
    assert dataset_main([*argv, "--no-strangers"]) == 2
    assert "already holds a dataset" in capsys.readouterr().err
    bad = ["paste", str(tmp_path / "missing"), "--out", str(tmp_path / "x"), "--images", "1"]
    assert dataset_main([*bad, "--no-strangers"]) == 2
    assert "missing" in capsys.readouterr().err
