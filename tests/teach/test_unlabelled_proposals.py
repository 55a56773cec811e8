"""Which captures Teach proposes to label: the unlabelled ones, most uncertain first."""

from __future__ import annotations

import numpy as np

from sorter_gui.teach.captures import CaptureFolder
from sorter_gui.teach.labels import ImageLabels, LabelStore
from sorter_gui.teach.project import TeachProject
from sorter_gui.teach.proposals import proposals, unlabelled
from sorter_gui.vision.detection import Detection
from sorter_gui.vision.uncertainty import photo_uncertainty


def test_only_captures_not_marked_complete_are_proposed_most_uncertain_first(tmp_path) -> None:
    project = TeachProject(tmp_path)
    folder, store = CaptureFolder(project), LabelStore(project.captures)
    image = np.zeros((40, 60, 3), np.uint8)
    done, pending, bare, broken = (folder.save(image, {}) for _ in range(4))
    store.save(ImageLabels(done.image, 60, 40, complete=True))
    store.save(ImageLabels(pending.image, 60, 40))
    store.path_for(broken.image).write_text("{not json")
    assert unlabelled(folder, store) == [pending, bare]  # the unreadable one is left out

    sure = photo_uncertainty([Detection((0, 0, 9, 9), 0, 0, 0.99, 5.0, 1.0)], 0.5)
    unsure = photo_uncertainty([Detection((0, 0, 9, 9), 0, 0, 0.51, 5.0, 1.0)], 0.5)
    ranked = proposals([(pending, sure), (bare, unsure)])
    assert [p.frame for p in ranked] == [bare, pending]
    assert ranked[0].uncertainty is unsure
