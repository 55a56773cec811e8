"""The simulator's strangers as copy-paste clutter: rendered cut-outs, drawn, never labelled."""

from __future__ import annotations

import tomllib
from importlib.metadata import EntryPoint
from pathlib import Path

import numpy as np
import pytest
from paste_fixtures import write_dataset

from sorter_gui.sim.paste_clutter import StrangerClutter, clutter_kinds, stranger_clutter
from sorter_gui.sim.stranger_looks import STRANGER_KINDS
from sorter_gui.vision.copy_paste import CopyPasteOptions, write_paste_dataset
from sorter_gui.vision.paste_scene import PasteOptions


def test_kinds_named_like_a_part_are_left_out_unless_asked_for():
    assert clutter_kinds(None, ("bolt", "nut")) == tuple(k for k in STRANGER_KINDS if k != "nut")
    assert clutter_kinds(["nut", "coin"], ("nut",)) == ("nut", "coin")
    with pytest.raises(ValueError, match="unknown stranger 'bolt'"):
        clutter_kinds(["bolt"], ())


@pytest.mark.parametrize("kind", STRANGER_KINDS)
def test_a_stranger_renders_as_an_unlabelled_cutout_sized_to_the_parts(kind):
    clutter = StrangerClutter((kind,))
    small = clutter(np.random.default_rng(1), 20.0)
    large = clutter(np.random.default_rng(1), 80.0)
    for cut in (small, large):
        assert cut.category == -1 and cut.method == "rendered"
        assert cut.pixels.shape[:2] == cut.alpha.shape and cut.mask.any()
    assert large.alpha.size > 4 * small.alpha.size


def test_strangers_are_drawn_on_the_table_but_never_labelled(tmp_path):
    dataset = write_dataset(tmp_path / "photos")
    parts_only = write_paste_dataset(
        dataset, tmp_path / "bare", 3, seed=2, options=CopyPasteOptions(photometric=None)
    )
    options = CopyPasteOptions(paste=PasteOptions(clutter_range=(3, 3)), photometric=None)
    clutter = stranger_clutter(None, dataset.categories)
    cluttered = write_paste_dataset(
        dataset, tmp_path / "cluttered", 3, seed=2, options=options, clutter=clutter
    )
    assert {a.category for a in cluttered.annotations} <= {0, 1}
    assert cluttered.info["clutter"] == "given"
    bare = parts_only.read_image(parts_only.images[0])
    assert bare.shape == cluttered.read_image(cluttered.images[0]).shape
    assert any(
        not np.array_equal(parts_only.read_image(a), cluttered.read_image(b))
        for a, b in zip(parts_only.images, cluttered.images, strict=True)
    )


def test_the_declared_entry_point_names_the_clutter_factory():
    project = tomllib.loads((Path(__file__).resolve().parents[2] / "pyproject.toml").read_text())
    value = project["project"]["entry-points"]["sorter_gui.dataset_renderers"]["strangers"]
    point = EntryPoint("strangers", value, "sorter_gui.dataset_renderers")
    assert point.load() is stranger_clutter
