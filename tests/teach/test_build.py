"""From labelled captures to datasets sorter-train accepts; other tools' formats both ways."""

from __future__ import annotations

from dataclasses import replace

import pytest
from teach_data import PARTS, project_with_frames

from sorter_gui.teach.build import (
    BuildError,
    build_datasets,
    complete_frames,
    export_project,
    import_into_project,
    split,
    split_test,
)
from sorter_gui.teach.captures import CaptureFolder
from sorter_gui.teach.labels import LabelStore
from sorter_gui.teach.project import TeachProject
from sorter_gui.vision.dataset import CocoDataset


def test_complete_images_become_train_val_and_test(tmp_path):
    project, folder, store = project_with_frames(tmp_path / "p", n=6, complete=5)
    built = build_datasets(folder, store, list(PARTS), tmp_path / "run")
    assert built.train_images + built.val_images + built.test_images == 5 and built.boxes == 10
    assert built.test_images >= 1 and built.val_images >= 1 and built.train_images >= 1
    train, val = CocoDataset.load(built.train), CocoDataset.load(built.val)
    test = CocoDataset.load(built.test)
    assert train.categories == PARTS == val.categories == test.categories
    splits = [{e.file_name for e in d.images} for d in (train, val, test)]
    names = set().union(*splits)
    assert len(names) == 5 and not names & {f.image for f in folder.frames()[5:]}
    # the three splits share no photo: training never sees the test photos
    assert sum(len(x) for x in splits) == 5
    a = train.annotations[0]
    assert a.rbox is not None and a.angle == pytest.approx(30.0) and a.direction == 1
    # the images are the captures themselves (hard links where possible), not re-encoded
    src = project.captures / train.images[0].file_name
    assert (built.train / train.images[0].file_name).read_bytes() == src.read_bytes()


def test_the_test_split_keeps_its_photos_as_more_are_labelled(tmp_path):
    _, folder, store = project_with_frames(tmp_path / "p", n=30, complete=12)
    items = complete_frames(folder, store)
    first, _ = split_test(items, 0.2, seed=0)
    for frame in folder.frames()[12:]:
        labels = store.load(frame.image, frame.width, frame.height)
        store.save(replace(labels, complete=True))
    later, rest = split_test(complete_frames(folder, store), 0.2, seed=0)
    names = {f.image for f, _ in later}
    assert {f.image for f, _ in first} <= names and not names & {f.image for f, _ in rest}
    assert 1 <= len(later) < 30 and len(later) + len(rest) == 30
    # another seed draws another test split
    other, _ = split_test(complete_frames(folder, store), 0.2, seed=1)
    assert {f.image for f, _ in other} != names
    with pytest.raises(BuildError, match="at least 3"):
        split_test(items[:2])


def test_split_and_refusals(tmp_path):
    assert [len(s) for s in split(list(range(10)), 0.2)] == [8, 2]
    assert [len(s) for s in split([1, 2], 0.2)] == [1, 1]
    with pytest.raises(BuildError, match="at least 2"):
        split([1], 0.2)
    _, folder, store = project_with_frames(tmp_path / "p", n=3)
    with pytest.raises(BuildError, match="not in the catalogue"):
        build_datasets(folder, store, ["resistor"], tmp_path / "run")
    with pytest.raises(BuildError, match="no parts"):
        build_datasets(folder, store, [], tmp_path / "run2")


@pytest.mark.parametrize("fmt", ["yolo-obb", "dota", "coco"])
def test_export_then_import_gives_the_same_boxes(tmp_path, fmt):
    _, folder, store = project_with_frames(tmp_path / "p", n=3)
    export_project(folder, store, list(PARTS), fmt, tmp_path / "out")
    other = TeachProject(tmp_path / "q")
    folder2, store2 = CaptureFolder(other), LabelStore(other.captures)
    done = import_into_project(tmp_path / "out", fmt, folder2, store2)
    assert done.images == 3 and done.boxes == 6 and set(done.parts) == set(PARTS)
    for a, b in zip(folder.frames(), folder2.frames(), strict=True):
        la = store.load(a.image, a.width, a.height)
        lb = store2.load(b.image, b.width, b.height)
        assert lb.complete
        for x, y in zip(
            sorted(la.boxes, key=lambda k: k.part),
            sorted(lb.boxes, key=lambda k: k.part),
            strict=True,
        ):
            assert x.part == y.part and y.oriented
            assert x.rbox.isclose(y.rbox, px=0.05, deg=0.05)


def test_import_of_axis_aligned_labels_has_no_direction(tmp_path):
    _, folder, store = project_with_frames(tmp_path / "p", n=3)
    export_project(folder, store, list(PARTS), "yolo", tmp_path / "out")
    other = TeachProject(tmp_path / "q")
    import_into_project(tmp_path / "out", "yolo", CaptureFolder(other), LabelStore(other.captures))
    frame = CaptureFolder(other).frames()[0]
    labels = LabelStore(other.captures).load(frame.image, frame.width, frame.height)
    assert labels.boxes and all(not b.oriented and b.direction is None for b in labels.boxes)
    built = build_datasets(
        CaptureFolder(other), LabelStore(other.captures), list(PARTS), tmp_path / "r"
    )
    assert all(a.direction is None for a in CocoDataset.load(built.train).annotations)
