"""Where ``sorter-job`` reads its config and writes its files: the user's config file when no
--config is given, records and log in the user's folders, nothing in the working folder."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from sorter_gui import paths
from sorter_gui.config import save_toml
from sorter_gui.sim.cell_config import sim_config


def run_job(cwd: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "sorter_gui.cell.job_cli", *args],
        cwd=cwd,
        env=dict(os.environ),
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_the_users_config_file_and_folders(tmp_path: Path) -> None:
    # the kind table: the job ends done, so the log holds "table clear"
    config = sim_config(tmp_path / "unused.sqlite", parts=3, time_scale=0.02, table="apart")
    config = config.model_copy(update={"job": config.job.model_copy(update={"records": None})})
    save_toml(paths.config_file(), config)
    work = tmp_path / "work"
    work.mkdir()
    proc = run_job(work, "--json")
    assert proc.returncode == 0, proc.stderr
    assert f"config {paths.config_file()} (the user's config)" in proc.stderr
    assert f"records {paths.records_file()}" in proc.stderr
    assert f"log file {paths.log_file('sorter-job')}" in proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["parts_left"] == 0
    assert paths.records_file().is_file()
    assert "job done: table clear" in paths.log_file("sorter-job").read_text()  # INFO, even
    assert list(work.iterdir()) == []  # with --json's quiet console; nothing in the cwd


def test_relative_records_are_beside_the_config_file(tmp_path: Path) -> None:
    folder = tmp_path / "cell"
    folder.mkdir()
    (folder / "cell.toml").write_text(
        '[camera]\nbackend = "sim"\n[detector]\nkind = "classic"\n'
        '[arm]\ntime_scale = 0.02\n[sim]\nparts = 2\ntable = "apart"\n'  # exits 0: a clear table
        '[job]\nrecords = "records/jobs.sqlite"\n'
    )
    proc = run_job(tmp_path, "--config", str(folder / "cell.toml"), "--json")
    assert proc.returncode == 0, proc.stderr
    assert (folder / "records" / "jobs.sqlite").is_file()
    assert not (tmp_path / "records").exists()
