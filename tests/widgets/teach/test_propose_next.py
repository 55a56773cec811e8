"""Teach > Label > Propose next photos: frames captured from the simulated cell's camera,
one labelled; the others ranked by the cell's detector off the window's thread, most uncertain
first with the score and reason; a double click opens the proposed photo in the editor."""

from __future__ import annotations

from PySide6.QtCore import Qt
from teach_helpers import capture_tables, open_teach

from sorter_gui.vision.uncertainty import photo_uncertainty

#: the classical detector on three 5-Mpixel frames, on a busy machine
RANK_TIMEOUT_MS = 60_000


def test_propose_ranks_the_unlabelled_captures_and_opens_one(qtbot, window, cell_config):
    ws = open_teach(qtbot, window, cell_config)
    capture_tables(qtbot, ws, cell_config, 3)
    frames = ws.folder.frames()
    page = ws.page("Label")
    panel = ws.proposals_panel
    assert panel.isVisible() and page.index == 0
    qtbot.keyClick(page.editor.view, Qt.Key.Key_C)  # the first: every part labelled
    assert page.editor.labels.complete

    with qtbot.waitSignal(ws.proposing.finished, timeout=RANK_TIMEOUT_MS):
        qtbot.mouseClick(panel.propose_button, Qt.MouseButton.LeftButton)
        assert not panel.propose_button.isEnabled()  # scoring runs in its own thread
    proposed = [p.frame.image for p in panel.proposals]
    assert sorted(proposed) == sorted(f.image for f in frames[1:])  # the labelled one is not
    scores = [p.uncertainty.score for p in panel.proposals]
    assert scores == sorted(scores, reverse=True)
    assert panel.list.count() == 2 and panel.propose_button.isEnabled()
    for row, p in enumerate(panel.proposals):
        text = panel.list.item(row).text()
        assert f"{p.uncertainty.score:5.2f}" in text and p.uncertainty.reason in text
    # the score is the cell's detector's, measured on the photo as saved
    top = panel.proposals[0]
    found, threshold = ws.services.detector.candidates_now(ws.folder.read(top.frame))
    expected = photo_uncertainty(found, threshold, cell_config.job.min_angle_confidence)
    assert top.uncertainty == expected

    # a double click on the second proposal (an item view takes a press before it)
    at = panel.list.visualItemRect(panel.list.item(1)).center()
    qtbot.mouseClick(panel.list.viewport(), Qt.MouseButton.LeftButton, pos=at)
    qtbot.mouseDClick(panel.list.viewport(), Qt.MouseButton.LeftButton, pos=at)
    assert page.editor.labels.image == panel.proposals[1].frame.image
    assert page.frames[page.index].image == panel.proposals[1].frame.image

    # once every capture is labelled there is nothing to propose
    for frame in frames[1:]:
        assert page.open_image(frame.image)
        qtbot.keyClick(page.editor.view, Qt.Key.Key_C)
    assert not panel.propose()
    assert "nothing to propose" in panel.status.text()
