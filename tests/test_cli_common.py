"""Every console script shares the common options, answers --version and explains every option
in plain text; bad numbers and output paths are refused before anything runs."""

from __future__ import annotations

import argparse
import importlib
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from sorter_gui import cli_common
from sorter_gui.version import version

PYPROJECT = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())
PROJECT = PYPROJECT["project"]
SCRIPTS = {**PROJECT["scripts"], **PROJECT["gui-scripts"]}
TAKES_CONFIG = {"sorter-job", "sorter-gui", "sorter-train"}


def parser_of(entry: str) -> argparse.ArgumentParser:
    module = importlib.import_module(entry.split(":")[0])
    return module.build_parser()


def main_of(entry: str):
    module_name, function = entry.split(":")
    return getattr(importlib.import_module(module_name), function)


def all_parsers(parser: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
    found = [parser]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                found += all_parsers(sub)
    return found


def test_every_script_is_declared_once() -> None:
    names = set(PROJECT["scripts"]) | set(PROJECT["gui-scripts"])
    assert names == {
        "sorter-plan",
        "sorter-arm",
        "sorter-camera",
        "sorter-dataset",
        "sorter-eval",
        "sorter-detect",
        "sorter-train",
        "sorter-calibrate",
        "sorter-job",
        "sorter-opcua",
        "sorter-gui",
    }
    assert "sorter-gui" in PROJECT["gui-scripts"]  # no console window on Windows


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_version(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exited:
        main_of(SCRIPTS[name])(["--version"])
    assert exited.value.code == 0
    assert capsys.readouterr().out.strip() == f"{name} {version()}"


def test_version_is_the_package_metadata() -> None:
    import sorter_gui

    assert version() == PROJECT["version"] == sorter_gui.__version__


def test_python_m_sorter_gui_is_the_window_with_its_options() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "sorter_gui", "--version"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0 and done.stdout.strip() == f"sorter-gui {version()}"
    done = subprocess.run(
        [sys.executable, "-m", "sorter_gui", "--help"], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0
    assert done.stdout == parser_of(SCRIPTS["sorter-gui"]).format_help()


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_common_options_mean_the_same_everywhere(name: str) -> None:
    reference = {a.dest: a for a in cli_common.common_options("x")._actions}
    for parser in all_parsers(parser_of(SCRIPTS[name])):
        actions = {a.dest: a for a in parser._actions}
        for dest in ("verbose", "log_file"):
            assert actions[dest].option_strings == reference[dest].option_strings, parser.prog
            assert actions[dest].help == reference[dest].help, parser.prog
    top = {a.dest: a for a in parser_of(SCRIPTS[name])._actions}
    assert "version" in top
    assert ("config" in top) == (name in TAKES_CONFIG)


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_help_is_plain_text_and_every_option_has_a_line(name: str) -> None:
    for parser in all_parsers(parser_of(SCRIPTS[name])):
        text = parser.format_help()
        for markup in ("``", "`", ":class:", ":func:", ":mod:", "**"):
            assert markup not in text, f"{parser.prog}: {markup!r} in its help"
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for choice in action._choices_actions:
                    assert choice.help, f"{parser.prog} {choice.dest}: no help line"
                continue
            assert action.help and action.help.strip(), f"{parser.prog} {action.dest}: no help"


@pytest.mark.parametrize("flag", ["-v", "--verbose"])
def test_verbose_goes_before_or_after_a_subcommand(flag: str) -> None:
    parser = parser_of(SCRIPTS["sorter-camera"])
    assert parser.parse_args([flag, "list"]).verbose is True
    assert parser.parse_args(["list", flag]).verbose is True
    assert parser.parse_args(["list"]).verbose is False


# --- number types ----------------------------------------------------------------------------


@pytest.mark.parametrize("text", ["nan", "inf", "-inf", "NaN", "1e400", "x", ""])
def test_finite_refuses_what_is_not_a_finite_number(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError):
        cli_common.finite(text)


def test_bounded_numbers() -> None:
    assert cli_common.number(0, 1)("0.5") == 0.5
    with pytest.raises(argparse.ArgumentTypeError, match="at most 1"):
        cli_common.number(0, 1)("2")
    with pytest.raises(argparse.ArgumentTypeError, match="above 0"):
        cli_common.positive("0")
    assert cli_common.integer(1, 10)("10") == 10
    for bad in ("11", "0", "1e8", "2.5", "nan"):
        with pytest.raises(argparse.ArgumentTypeError):
            cli_common.integer(1, 10)(bad)
    assert math.isfinite(cli_common.finite("1e300"))


# --- output paths ----------------------------------------------------------------------------


def test_output_file_checks(tmp_path: Path) -> None:
    assert cli_common.output_file(tmp_path / "new" / "deeper" / "a.json", "--out")
    assert not (tmp_path / "new").exists()  # checked, nothing created
    with pytest.raises(cli_common.UsageError, match="is a folder"):
        cli_common.output_file(tmp_path, "--out")
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    with pytest.raises(cli_common.UsageError, match="cannot be created"):
        cli_common.output_file(blocker / "a.json", "--out")
    with pytest.raises(cli_common.UsageError, match="exists and is not a folder"):
        cli_common.output_dir(blocker, "--out")
    with pytest.raises(cli_common.UsageError, match="cannot be created"):
        cli_common.output_dir(blocker / "frames", "--out")
    assert cli_common.output_dir(tmp_path / "frames", "--out") == tmp_path / "frames"


def test_sorter_job_help_points_to_its_history_command() -> None:
    from sorter_gui.cell import job_cli

    assert "sorter-job history" in parser_of(SCRIPTS["sorter-job"]).format_help()
    assert "--job N" in job_cli.build_history_parser().format_help()
