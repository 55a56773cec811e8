"""Which captures to label next: the unlabelled ones, most uncertain for the current model first
(:mod:`sorter_gui.vision.uncertainty` says why each is uncertain)."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

from sorter_gui.teach.captures import CapturedFrame, CaptureFolder
from sorter_gui.teach.labels import LabelFileError, LabelStore
from sorter_gui.vision.uncertainty import Uncertainty, rank

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Proposal:
    frame: CapturedFrame
    uncertainty: Uncertainty


def unlabelled(folder: CaptureFolder, store: LabelStore) -> list[CapturedFrame]:
    """The captures not marked "every part labelled" (pending pre-labels included); a frame
    whose label file cannot be read is left out, with a warning."""
    found = []
    for frame in folder.frames():
        try:
            labels = store.load(frame.image, frame.width, frame.height)
        except LabelFileError as exc:
            log.warning("%s", exc)
            continue
        if not labels.complete:
            found.append(frame)
    return found


def proposals(scored: Sequence[tuple[CapturedFrame, Uncertainty]]) -> list[Proposal]:
    """The scored frames, most uncertain first (equal scores by image name)."""
    by_name = {frame.image: frame for frame, _ in scored}
    ranked = rank([(frame.image, u) for frame, u in scored])
    return [Proposal(by_name[r.name], r.uncertainty) for r in ranked]
