"""``sorter-job`` as a user runs it: a real process, its output and exit code."""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

import pytest

from sorter_gui import shipped
from sorter_gui.config import load_app_config, save_toml
from sorter_gui.sim.cell_config import sim_config

CLI = [sys.executable, "-m", "sorter_gui.cell.job_cli"]


def run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout)


def test_json_summary_on_the_simulated_cell(tmp_path: Path):
    config = tmp_path / "cell.toml"
    # the kind table: every part picked at the first attempt (the hostile one: test_job_copes)
    cfg = sim_config(tmp_path / "jobs.sqlite", parts=5, time_scale=0.02, table="apart")
    save_toml(config, cfg)
    proc = run("--config", str(config), "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["parts_found"] >= 5  # a part seen twice is picked once, then found clear
    assert summary["parts_left"] == 0
    assert summary["picks"] == {"done": summary["parts_found"], "failed": 0, "retried": 0}
    assert set(summary["per_category"]) == {"stabilivolt", "drcode", "inductance"}
    assert summary["path_mm"]["planned"] <= summary["path_mm"]["detection_order"]
    assert summary["phase_seconds"]["picking"] > 0
    assert (tmp_path / "jobs.sqlite").is_file()
    assert "[picking]" in proc.stderr  # progress goes to stderr with --json


def test_plain_output_and_sim_flag(tmp_path: Path):
    config = tmp_path / "cell.toml"
    cfg = sim_config(tmp_path / "jobs.sqlite", parts=3, time_scale=0.02, table="apart")  # "done:"
    save_toml(
        config,
        cfg.model_copy(
            update={
                "camera": cfg.camera.model_copy(update={"backend": "folder", "folder": tmp_path})
            }
        ),
    )
    proc = run("--config", str(config), "--sim", "--no-records")
    assert proc.returncode == 0, proc.stderr
    assert re.match(r"done: \d+ found, 0 left", proc.stdout.splitlines()[-1])
    assert not (tmp_path / "jobs.sqlite").exists()


def test_shipped_config_is_valid_and_simulated():
    config = load_app_config(shipped.config_file())
    assert config.camera.backend == "sim" and config.arm.backend == "sim"
    assert config.arm.time_scale < 1.0


def test_bad_config_is_one_line(tmp_path: Path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[arm]\nspeed_mm_s = -5\n")
    proc = run("--config", str(bad))
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0
    assert "arm.speed_mm_s" in proc.stderr and "Traceback" not in proc.stderr
    proc = run("--config", str(tmp_path / "missing.toml"))
    assert proc.returncode == 2 and "not found" in proc.stderr


def test_ctrl_c_stops_the_arm_and_exits_130(tmp_path: Path):
    config = tmp_path / "cell.toml"
    save_toml(config, sim_config(tmp_path / "jobs.sqlite", parts=4, time_scale=0.5))
    proc = subprocess.Popen(
        [*CLI, "--config", str(config)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        for line in proc.stdout:  # progress lines, until the first pick starts
            if line.startswith("[picking]"):
                break
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130
    assert "interrupted (arm emergency-stopped)" in err and "Traceback" not in err


# --- killed and resumed; history ----------------------------------------------------------


def _sim_files(tmp_path: Path, parts: int = 6, time_scale: float = 0.1):
    # the kind table: resuming and the records are checked on jobs that end done (exit 0)
    config = tmp_path / "cell.toml"
    cfg = sim_config(tmp_path / "jobs.sqlite", parts=parts, time_scale=time_scale, table="apart")
    save_toml(config, cfg)
    return config, cfg


def _kill_after_picks(config: Path, sig: signal.Signals, picks: int) -> int:
    proc = subprocess.Popen(
        [*CLI, "--config", str(config)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    try:
        seen = 0
        for line in proc.stdout:  # progress lines: "  1. r0p6 ... : picked"
            if line.rstrip().endswith(": picked"):
                seen += 1
                if seen == picks:
                    break
        assert seen == picks, "the job ended before it could be killed"
        proc.send_signal(sig)  # during the next pick cycle
        proc.communicate(timeout=60)
    finally:
        proc.kill()
    return proc.returncode


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT], ids=str)
def test_killed_mid_job_and_resumed_every_part_ends_in_its_bin_once(tmp_path: Path, sig):
    from sorter_gui.sim import make_scene

    config, cfg = _sim_files(tmp_path)
    code = _kill_after_picks(config, sig, 2)
    assert code != 0
    history = run("history", "--config", str(config), "--json")
    assert history.returncode == 0, history.stderr
    (job,) = json.loads(history.stdout)
    # on SIGTERM and SIGINT the exit guard stops the arm and the job records itself
    # interrupted; SIGKILL leaves it running in the file, and history shows its process gone
    assert job["state"] == "interrupted"
    if sig == signal.SIGKILL:
        assert "(pid " in job["reason"] and "is gone" in job["reason"]
    proc = run("--config", str(config), "--resume", "--json")
    assert proc.returncode == 0, proc.stderr[-2000:]
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["state"] == "done" and summary["session"] == 1
    assert "resuming job 1 (run 2)" in proc.stderr
    # the simulated table, as the resumed process left it: every part in its bin, once
    world = json.loads((tmp_path / "jobs.sqlite.world.json").read_text())
    scene = make_scene(cfg.sim.seed, cfg.sim.parts)
    assert world["table"] == [] and world["held"] is None
    in_bins = [(name, p["id"]) for name, items in world["bins"].items() for p in items]
    assert sorted(i for _, i in in_bins) == sorted(p.id for p in scene.parts)
    by_id = {p.id: p for p in scene.parts}
    assert all(by_id[i].category_name == name for name, i in in_bins)
    # the records: one done pick per part, nothing left open
    detail = json.loads(run("history", "--config", str(config), "--job", "1", "--json").stdout)
    picks = detail["picks"]
    assert {p["status"] for p in picks} <= {"done", "aborted"}
    done = [p for p in picks if p["status"] == "done"]
    matched = [
        min(scene.parts, key=lambda q: math.dist(q.center, (p["x_mm"], p["y_mm"]))).id for p in done
    ]
    assert sorted(matched) == sorted(by_id)  # every part recorded once, none twice
    assert detail["job"]["state"] == "done" and detail["job"]["sessions"] == 2
    kinds = [e["kind"] for e in detail["events"]]
    assert "interrupted" in kinds and "resumed" in kinds and kinds[-1] == "done"
    assert {(r["session"], r["round"]) for r in detail["rounds"]} >= {(0, 0), (1, 0)}


def test_the_next_start_says_a_job_was_interrupted(tmp_path: Path):
    config, _ = _sim_files(tmp_path, parts=3, time_scale=0.05)
    assert _kill_after_picks(config, signal.SIGKILL, 1) == -signal.SIGKILL
    proc = run("--config", str(config), "--json")  # a new job, not a resume
    assert proc.returncode == 0
    assert "job 1 was interrupted" in proc.stderr and "sorter-job --resume" in proc.stderr
    assert json.loads(proc.stdout.splitlines()[-1])["job_id"] == 2
    table = run("history", "--config", str(config))
    lines = table.stdout.splitlines()
    assert lines[1].split()[:2] == ["2", "done"] and lines[2].split()[:2] == ["1", "interrupted"]
    # job 1's simulated table was overwritten by job 2: not resumable on the simulated cell
    proc = run("--config", str(config), "--resume", "1")
    assert proc.returncode == 2 and "only the latest job can be resumed" in proc.stderr


def test_resume_refusals_are_one_line(tmp_path: Path):
    config, _ = _sim_files(tmp_path, parts=2, time_scale=0.05)
    for args, expected in (
        (["--resume"], "no job to resume"),
        (["--resume", "--no-records"], "--resume needs the job records"),
    ):
        _one_line(run("--config", str(config), *args), expected)
    assert run("--config", str(config)).returncode == 0
    for args, expected in ((["--resume"], "job 1 is done"), (["--resume", "7"], "no job 7")):
        _one_line(run("--config", str(config), *args), expected)
    _one_line(run("history", "--config", str(config), "--job", "9"), "no job 9")
    text = run("history", "--config", str(config), "--job", "1").stdout
    assert text.startswith("job 1: done (table clear)") and "r0p1" in text


# --- bad records files and config contents: one line, exit 2 ------------------------------


LOG_LINE = re.compile(r"^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d+ ")


def _one_line(proc: subprocess.CompletedProcess[str], *expected: str) -> None:
    """Exit 2 with one message line (besides the log lines the run wrote before it)."""
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if not LOG_LINE.match(line)]
    assert len(lines) == 1 and lines[0].startswith("sorter-job"), proc.stderr
    for text in expected:
        assert text in lines[0], lines[0]


@pytest.mark.parametrize(
    "content, expected",
    [
        (b"SQLite format 3\x00" + b"\x07" * 2000, "not a usable SQLite database"),
        (b"not a database at all\n" * 50, "not a usable SQLite database"),
    ],
    ids=["corrupt", "text"],
)
def test_a_records_file_that_is_not_records_is_one_line(tmp_path: Path, content, expected):
    config, _ = _sim_files(tmp_path, parts=2)
    (tmp_path / "jobs.sqlite").write_bytes(content)
    _one_line(run("--config", str(config)), "jobs.sqlite", expected)
    _one_line(run("history", "--config", str(config)), "jobs.sqlite", expected)


def test_a_foreign_or_locked_records_file_is_one_line(tmp_path: Path):
    import sqlite3

    from support import records_locked

    config, _ = _sim_files(tmp_path, parts=2)
    with sqlite3.connect(tmp_path / "jobs.sqlite") as conn:
        conn.execute("CREATE TABLE customers (name TEXT)")
    _one_line(run("--config", str(config)), "another program's SQLite database (tables customers)")
    (tmp_path / "jobs.sqlite").unlink()
    assert run("--config", str(config), "--no-records").returncode == 0
    run("history", "--config", str(config))  # creates nothing
    proc = run("--config", str(config))
    assert proc.returncode == 0
    with records_locked(tmp_path / "jobs.sqlite"):
        _one_line(run("--config", str(config)), "jobs.sqlite", "locked by another program")


@contextmanager
def read_only(paths: list[Path]):
    """Make files read-only for this user: chmod for a normal user; for root, who writes
    read-only files regardless, the immutable attribute (chattr +i)."""
    if os.geteuid() != 0:
        for path in paths:
            path.chmod(0o444)
        yield
        return
    if shutil.which("chattr") is None:
        pytest.skip("running as root without chattr: a read-only file cannot be made")
    done = []
    try:
        for path in paths:
            if subprocess.run(["chattr", "+i", str(path)], capture_output=True).returncode:
                pytest.skip(f"running as root and chattr +i is refused on {path}")
            done.append(path)
        yield
    finally:
        for path in done:
            subprocess.run(["chattr", "-i", str(path)], capture_output=True)


def test_a_read_only_records_file_is_one_line(tmp_path: Path):
    config, _ = _sim_files(tmp_path, parts=2)
    assert run("--config", str(config)).returncode == 0
    records = tmp_path / "jobs.sqlite"
    with read_only(sorted(tmp_path.glob("jobs.sqlite*"))):
        _one_line(run("--config", str(config)), str(records), "read-only")
        history = run("history", "--config", str(config))
        assert history.returncode == 0 and "done" in history.stdout  # reading still works


def _config_file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "cell.toml"
    path.write_text(text)
    return path


def test_config_contents_that_cannot_be_used_are_one_line(tmp_path: Path):
    records = f'[job]\nrecords = "{tmp_path / "jobs.sqlite"}"\n'
    cases = [
        ("", "the configuration file is empty"),
        ("# only a comment\n\n", "the configuration file is empty"),
        (records + "[sim]\nparts = 200\n", "sim.parts = 200: make_hostile_scene: no room for"),
        (
            records + '[sim]\nparts = 200\ntable = "apart"\n',
            "sim.parts = 200: make_scene: could not place 200",
        ),
        (
            records + f'[calibration]\nfile = "{tmp_path / "none.json"}"\n',
            "calibration.file: ",
        ),
        (records + "[camera]\nwidth = 1000000\n", "camera.width"),
    ]
    for text, expected in cases:
        _one_line(run("--config", str(_config_file(tmp_path, text))), expected)
    assert not (tmp_path / "jobs.sqlite").exists()  # refused before anything was written


def test_poisoned_models_are_one_line(tmp_path: Path):
    import torch

    from sorter_gui.vision.diffddet.checkpoint import save_checkpoint
    from sorter_gui.vision.diffddet.config import ModelConfig
    from sorter_gui.vision.diffddet.model import DiffDDet

    model = DiffDDet(ModelConfig(input_width=64, input_height=64))
    good_val = {"val": {"category_direction_map50": 0.9}}
    nan_map = save_checkpoint(
        tmp_path / "nan_map.pt", model, {"val": {"category_direction_map50": float("nan")}}
    )
    inf_map = save_checkpoint(
        tmp_path / "inf_map.pt", model, {"val": {"category_direction_map50": float("inf")}}
    )
    with torch.no_grad():
        next(model.parameters()).fill_(float("nan"))
    nan_weights = save_checkpoint(tmp_path / "nan_weights.pt", model, good_val)
    for path, expected in (
        (nan_map, "recorded validation category_direction_map50 = nan"),
        (inf_map, "recorded validation category_direction_map50 = inf"),
        (nan_weights, "NaN or infinite value(s)"),
    ):
        text = (
            f'[job]\nrecords = "{tmp_path / "jobs.sqlite"}"\n'
            f'[detector]\nkind = "diffddet"\nmodel = "{path}"\nmin_map50 = 0.5\n'
        )
        _one_line(run("--config", str(_config_file(tmp_path, text))), "detector.model", expected)
