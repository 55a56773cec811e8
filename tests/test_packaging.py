"""The package as a user installs it: every module and shipped file in the wheel, and the wheel,
installed outside the checkout and run with an empty home from an empty folder, sorts the
simulated table and writes only into the user's folders."""

from __future__ import annotations

import fnmatch
import json
import os
import shutil
import site
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from sorter_gui import shipped

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
SETUPTOOLS = PYPROJECT["tool"]["setuptools"]
SCRIPTS = {**PYPROJECT["project"]["scripts"], **PYPROJECT["project"]["gui-scripts"]}


def test_every_package_and_shipped_folder_is_listed() -> None:
    code = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for p in (ROOT / "sorter_gui").rglob("__init__.py")
    }
    data = {"sorter_gui.resources"} | {
        "sorter_gui.resources." + ".".join(p.relative_to(ROOT / "resources").parts)
        for p in (ROOT / "resources").rglob("*")
        if p.is_dir() and p.name != "__pycache__"
    }
    assert set(SETUPTOOLS["packages"]) == code | data
    assert SETUPTOOLS["package-dir"] == {"sorter_gui.resources": "resources"}


def test_every_shipped_file_goes_into_the_wheel() -> None:
    patterns = SETUPTOOLS["package-data"]
    for path in (ROOT / "resources").rglob("*"):
        if not path.is_file() or path.name == "__init__.py" or "__pycache__" in path.parts:
            continue
        package = ".".join(
            ("sorter_gui", "resources", *path.parent.relative_to(ROOT / "resources").parts)
        )
        assert any(fnmatch.fnmatch(path.name, g) for g in patterns.get(package, ())), path


def test_the_shipped_files_are_read_through_importlib_resources() -> None:
    assert shipped.config_file().is_file() and shipped.model_file().is_file()
    assert "DiffDDet" in shipped.model_card()
    assert "diffddet_small" in shipped.detector_config_names()
    assert shipped.detector_config("diffddet_small").is_file()
    with pytest.raises(KeyError, match="diffddet_small"):
        shipped.detector_config("nope")


def _clean_copy(into: Path) -> Path:
    """The working tree as a clone of it would hold it: tracked and new files, nothing ignored
    (no venv, no build folders, no runs)."""
    listed = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        check=True,
        timeout=60,
    ).stdout.decode()
    for name in filter(None, listed.split("\0")):
        source = ROOT / name
        if source.is_file():
            target = into / name
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target)
    return into


def _tree(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*") if "__pycache__" not in p.parts}


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_a_wheel_installed_anywhere_sorts_the_simulated_table(tmp_path: Path) -> None:
    clone = _clean_copy(tmp_path / "clone")
    dist = tmp_path / "dist"
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "--no-input"]
    subprocess.run(
        [*pip, "wheel", str(clone), "--no-deps", "--no-build-isolation", "-q", "-w", str(dist)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    (wheel,) = dist.glob("sorter_gui-*.whl")
    target = tmp_path / "target"
    subprocess.run(
        [*pip, "install", "--no-deps", "-q", "--target", str(target), str(wheel)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    installed = _tree(target)
    assert "sorter_gui/resources/models/diffddet.pt" in installed
    home, work = tmp_path / "home", tmp_path / "work"
    home.mkdir()
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith(("XDG_", "PYTHON"))}
    # the dependencies from this environment's site-packages; the package only from the target
    # (-S: no .pth files, so no editable install of a checkout either)
    deps = [p for p in site.getsitepackages() if Path(p).is_dir()]
    env |= {
        "HOME": str(home),
        "PYTHONPATH": os.pathsep.join([str(target), *deps]),
        "PYTHONDONTWRITEBYTECODE": "1",
        "QT_QPA_PLATFORM": "offscreen",
    }

    def run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-S", *args],
            cwd=work,
            env=env,
            capture_output=True,
            text=True,
            timeout=timeout,
        )

    where = run("-c", "import sorter_gui, sorter_gui.shipped as s; print(sorter_gui.__file__);"
                      "print(s.config_file())")  # fmt: skip
    package_file, config = where.stdout.split()
    assert Path(package_file).is_relative_to(target) and Path(config).is_relative_to(target)

    job = run("-m", "sorter_gui.cell.job_cli", "--sim", "--json", timeout=600)
    summary = json.loads(job.stdout.strip().splitlines()[-1])
    # the shipped default is the hostile table: the job clears it (exit 0) or ends needing an
    # operator with each part it left listed (exit 1)
    ended = (job.returncode, summary["state"])
    assert ended in ((0, "done"), (1, "needs operator")), job.stderr[-3000:]
    assert summary["state"] == "done" or summary["left"], summary
    truth = summary["sim_truth"]
    assert truth["catalogue_parts"] == 12 and truth["sorted"] > 0, truth
    assert "(the shipped default)" in job.stderr
    data = home / ".local" / "share" / "sorter-gui"
    assert (data / "jobs.sqlite").is_file()  # the records, in the user's data folder
    assert (home / ".local" / "state" / "sorter-gui" / "log" / "sorter-job.log").is_file()
    assert _tree(work) == set()  # nothing in the working folder
    assert _tree(target) == installed  # nothing inside the package

    for name in sorted(SCRIPTS):
        done = run(str(target / "bin" / name), "--version")
        assert done.returncode == 0 and done.stdout.split()[0] == name, done.stderr
        assert done.stdout.split()[1] == PYPROJECT["project"]["version"]
    done = run("-m", "sorter_gui", "--version")
    assert done.stdout.strip() == f"sorter-gui {PYPROJECT['project']['version']}"

    gui = run("-m", "sorter_gui", "--sim", "--quit-after", "2", timeout=300)
    assert gui.returncode == 0, gui.stderr[-3000:]
    assert (home / ".local" / "state" / "sorter-gui" / "log" / "sorter-gui.log").is_file()
    assert _tree(work) == set() and _tree(target) == installed
