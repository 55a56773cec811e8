"""``sorter-gui`` as a user starts it: a real process on the simulated cell (offscreen)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from PySide6.QtGui import QImage

from sorter_gui import paths
from sorter_gui.cell.backends import build_cell
from sorter_gui.config import save_toml
from sorter_gui.sim.cell_config import job_budget_s, sim_config


def run(*args: str, timeout: float = 90) -> subprocess.CompletedProcess[str]:
    """The window as ``python -m sorter_gui`` starts it (the home is the test's own)."""
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    return subprocess.run(
        [sys.executable, "-m", "sorter_gui", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


def test_gui_runs_a_job_and_saves_a_screenshot(tmp_path: Path):
    # no --config: the user's config file (saved by the settings dialog) is what starts
    cfg = sim_config(tmp_path / "jobs.sqlite", parts=3, time_scale=0.05)
    save_toml(paths.config_file(), cfg)
    # start-up (~1.5 s before Start is clicked) plus the job's budget from the arm's timing;
    # with --start-job the window closes as soon as the job ends
    cell = build_cell(cfg)
    quit_after = 3.0 + job_budget_s(cell.arm, cfg, len(cell.world.parts), slack_s=30.0)
    shot = tmp_path / "shot.png"
    proc = run(
        "--start-job",
        "--quit-after",
        f"{quit_after:.1f}",
        "--screenshot",
        str(shot),
        timeout=quit_after + 60,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert f"config {paths.config_file()} (the user's config)" in proc.stderr
    assert "job picking" in proc.stderr
    # the hostile table (the default): the job clears it or hands what it left to a person
    ended = re.search(r"job (done: table clear|needs operator: \d+ part\(s\) left)", proc.stderr)
    assert ended, proc.stderr[-2000:]
    image = QImage(str(shot))
    assert not image.isNull() and image.width() >= 800
    log = paths.log_file("sorter-gui").read_text()
    assert f"job {ended[1]}" in log  # the rotating log file, in the user's log folder
    assert f"log file {paths.log_file('sorter-gui')}" in proc.stderr  # said at start
    qsettings = Path(os.environ["XDG_CONFIG_HOME"]) / "sorter_gui" / "sorter-gui.conf"
    assert qsettings.is_file()  # window geometry
    assert (tmp_path / "jobs.sqlite").is_file()


def test_a_screenshot_that_cannot_be_saved_is_not_claimed(tmp_path: Path):
    cfg = sim_config(tmp_path / "jobs.sqlite", parts=1, time_scale=0.05)
    save_toml(tmp_path / "cell.toml", cfg)
    shot = tmp_path / "shot.unknown-image-format"  # a name Qt cannot encode
    proc = run(
        "--config", str(tmp_path / "cell.toml"), "--quit-after", "1", "--screenshot", str(shot)
    )
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert "screenshot could not be written" in proc.stderr
    assert "screenshot saved" not in proc.stderr and not shot.exists()


def test_bad_config_is_one_line_and_a_dialog(tmp_path: Path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[camera]\nfps = 0\n")
    # the dialog closes itself after --quit-after (nobody clicks it offscreen)
    proc = run("--config", str(bad), "--quit-after", "0.5")
    assert proc.returncode == 2
    assert "camera.fps" in proc.stderr and "Traceback" not in proc.stderr
    assert "startup error shown in a dialog" in proc.stderr


def test_an_unusable_records_file_is_one_line_and_a_dialog_not_a_hung_window(tmp_path: Path):
    config = tmp_path / "cell.toml"
    save_toml(config, sim_config(tmp_path / "jobs.sqlite", parts=2))
    (tmp_path / "jobs.sqlite").write_bytes(b"SQLite format 3\x00" + b"\x07" * 4000)
    proc = run("--config", str(config), "--quit-after", "0.5", timeout=60)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "jobs.sqlite: not a usable SQLite database" in proc.stderr
    assert "startup error shown in a dialog" in proc.stderr


def test_the_startup_error_dialog_names_the_problem(qapp):
    from sorter_gui.app import startup_error_box

    box = startup_error_box("cell.toml: key 'camera.fps': Input should be greater than 0")
    assert box.windowTitle() == "sorter-gui cannot start" and "camera.fps" in box.text()
    box.deleteLater()
