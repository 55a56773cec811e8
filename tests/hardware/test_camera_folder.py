"""FolderCamera: recorded images or video played as a camera."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from camera_fixtures import render_scene, scene_index

from sorter_gui.hardware.camera import CameraError
from sorter_gui.hardware.folder_camera import EndOfRecording, FolderCamera


def _write(folder: Path, names_and_indices: list[tuple[str, int]]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for name, index in names_and_indices:
        cv2.imwrite(str(folder / name), render_scene(index))


def test_images_play_in_natural_name_order(tmp_path: Path) -> None:
    _write(tmp_path, [("frame10.png", 2), ("frame2.png", 1), ("frame1.png", 0)])
    (tmp_path / "notes.txt").write_text("not an image", encoding="utf-8")
    with FolderCamera(tmp_path, fps=None, loop=False) as camera:
        frames = [camera.grab() for _ in range(3)]
        with pytest.raises(EndOfRecording, match="3 frames"):
            camera.grab()
    assert [scene_index(f.image) for f in frames] == [0, 1, 2]
    assert [f.meta["source"] for f in frames] == ["frame1.png", "frame2.png", "frame10.png"]
    assert [f.frame_id for f in frames] == [0, 1, 2] and all(f.skipped == 0 for f in frames)


def test_looping_starts_again(tmp_path: Path) -> None:
    _write(tmp_path, [("a.png", 0), ("b.png", 1)])
    with FolderCamera(tmp_path, fps=None, loop=True) as camera:
        frames = [camera.grab() for _ in range(5)]
    assert [scene_index(f.image) for f in frames] == [0, 1, 0, 1, 0]
    assert [f.meta["pass"] for f in frames] == [0, 0, 1, 1, 2]


def test_a_slow_consumer_of_a_non_looping_recording_still_gets_the_last_frame(
    tmp_path: Path,
) -> None:
    _write(tmp_path, [(f"f{i}.png", i) for i in range(3)])
    camera = FolderCamera(tmp_path, fps=50.0, loop=False)
    with camera:
        camera.grab(timeout_s=1.0)
        camera._start -= 1.0  # a consumer that fell a second (50 frames) behind
        last = camera.grab(timeout_s=1.0)
        assert last.meta["index"] == 2 and last.skipped == 1
        with pytest.raises(EndOfRecording):
            camera.grab(timeout_s=1.0)


def test_video_file_plays_like_a_folder(tmp_path: Path) -> None:
    path = tmp_path / "recording.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (320, 256))
    assert writer.isOpened()
    for i in range(4):
        writer.write(render_scene(i))
    writer.release()
    with FolderCamera(path, fps=None, loop=True) as camera:
        frames = [camera.grab() for _ in range(6)]
        assert camera.info()["frames"] == 4
    assert [scene_index(f.image) for f in frames] == [0, 1, 2, 3, 0, 1]
    assert frames[0].image.shape == (256, 320, 3)


def test_single_image_file(tmp_path: Path) -> None:
    _write(tmp_path, [("only.png", 1)])
    with FolderCamera(tmp_path / "only.png", fps=None) as camera:
        assert scene_index(camera.grab().image) == 1


def test_grayscale_images_become_bgr(tmp_path: Path) -> None:
    cv2.imwrite(str(tmp_path / "grey.png"), np.full((40, 60), 77, np.uint8))
    with FolderCamera(tmp_path, fps=None) as camera:
        frame = camera.grab()
    assert frame.image.shape == (40, 60, 3) and int(frame.image[0, 0, 2]) == 77


def test_unreadable_images_are_counted_and_skipped(tmp_path: Path) -> None:
    _write(tmp_path, [("a.png", 0), ("c.png", 2)])
    (tmp_path / "b.png").write_bytes(b"not a png")
    with FolderCamera(tmp_path, fps=None, loop=False) as camera:
        frames = [camera.grab(), camera.grab()]
        assert camera.failed == 1
    assert [scene_index(f.image) for f in frames] == [0, 2]
    assert frames[1].skipped == 1  # the broken one is a gap in the ids


def test_all_images_unreadable_is_an_error(tmp_path: Path) -> None:
    for name in ("a.png", "b.png"):
        (tmp_path / name).write_bytes(b"junk")
    with FolderCamera(tmp_path, fps=None) as camera, pytest.raises(CameraError, match="none of"):
        camera.grab()


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda p: p / "missing", "no such folder or file"),
        (lambda p: p, "no images in the folder"),
        (lambda p: _text_file(p), "not an image or video file"),
        (lambda p: _fake_video(p), "cannot open as a video"),
    ],
)
def test_bad_sources_get_a_clear_message(tmp_path: Path, make, message: str) -> None:
    source = make(tmp_path)
    with pytest.raises(CameraError, match=message) as caught:
        FolderCamera(source).open()
    assert str(source) in str(caught.value)


def _text_file(folder: Path) -> Path:
    path = folder / "readme.txt"
    path.write_text("hello", encoding="utf-8")
    return path


def _fake_video(folder: Path) -> Path:
    path = folder / "broken.mp4"
    path.write_bytes(b"\x00" * 64)
    return path


def test_fps_must_be_positive() -> None:
    with pytest.raises(ValueError, match="fps"):
        FolderCamera(".", fps=0)
