"""Config resolution (--config > the user's file > the shipped default) and saves that keep the
user's file as written: comments, order, relative paths."""

from __future__ import annotations

from pathlib import Path

from sorter_gui import paths, shipped
from sorter_gui.cell.backends import model_file, records_file
from sorter_gui.config import BinConfig, load_app_config
from sorter_gui.user_config import load_config, resolve_config, save_config

USER_TEXT = """# my cell, tuned by hand
[camera]
backend = "sim"

[detector]
kind = "diffddet"
model = "models/mine.pt"  # beside this file

[planner]
# fewer generations: the tables are small
generations = 80

[job]
records = "records/jobs.sqlite"
"""


def write_user_config(folder: Path, text: str = USER_TEXT) -> Path:
    (folder / "models").mkdir(parents=True, exist_ok=True)
    (folder / "models" / "mine.pt").write_bytes(b"weights")
    path = folder / "config.toml"
    path.write_text(text)
    return path


def test_resolution_order(tmp_path: Path) -> None:
    source = resolve_config(None)
    assert source.kind == "shipped" and source.path == shipped.config_file()
    assert source.save_path == paths.config_file()  # the shipped file is never written
    user = write_user_config(paths.config_dir())
    source = resolve_config(None)
    assert (source.kind, source.path, source.save_path) == ("user", user, user)
    given = write_user_config(tmp_path)
    source = resolve_config(given)
    assert (source.kind, source.path, source.save_path) == ("given", given, given)


def test_the_user_folders_are_under_the_home(user_home: Path) -> None:
    for place in (paths.config_file(), paths.records_file(), paths.log_file("sorter-job")):
        assert place.is_relative_to(user_home)
    assert paths.config_file() == user_home / ".config" / "sorter-gui" / "config.toml"


def test_the_shipped_default_writes_nothing_into_the_package() -> None:
    config, source = load_config(None)
    assert source.kind == "shipped"
    assert config.job.records is None and records_file(config) == paths.records_file()
    assert config.detector.model is None and model_file(config) == shipped.model_file()
    assert model_file(config).is_file()
    # every path the shipped config names is absolute or unset: a copy of it works anywhere
    text = shipped.config_file().read_text()
    assert "records =" not in text and "model =" not in text


def test_a_save_keeps_comments_and_relative_paths(tmp_path: Path) -> None:
    path = write_user_config(tmp_path)
    old = load_app_config(path)
    assert old.detector.model == tmp_path / "models" / "mine.pt"  # resolved when used
    new = old.model_copy(
        update={"planner": old.planner.model_copy(update={"generations": 120, "population": 40})}
    )
    save_config(path, new, old)
    text = path.read_text()
    assert "# my cell, tuned by hand" in text and "# fewer generations" in text
    assert 'model = "models/mine.pt"  # beside this file' in text
    assert 'records = "records/jobs.sqlite"' in text
    assert "generations = 120" in text and "population = 40" in text
    assert "[arm]" not in text  # untouched sections are not added
    assert load_app_config(path) == new


def test_a_typed_relative_path_is_saved_as_typed(tmp_path: Path) -> None:
    path = write_user_config(tmp_path)
    old = load_app_config(path)
    typed = old.model_copy(
        update={"job": old.job.model_copy(update={"records": Path("elsewhere/j.sqlite")})}
    )
    resolved = typed.model_copy(
        update={"job": typed.job.model_copy(update={"records": tmp_path / "elsewhere/j.sqlite"})}
    )
    save_config(path, resolved, old, typed)
    assert 'records = "elsewhere/j.sqlite"' in path.read_text()
    assert load_app_config(path).job.records == tmp_path / "elsewhere" / "j.sqlite"


def test_values_removed_and_bins_added(tmp_path: Path) -> None:
    path = write_user_config(tmp_path)
    old = load_app_config(path)
    new = old.model_copy(
        update={
            "detector": old.detector.model_copy(update={"model": None}),
            "bins": {"drcode": BinConfig(x_mm=20.0, y_mm=250.0)},
        }
    )
    save_config(path, new, old)
    text = path.read_text()
    assert "model =" not in text and "[bins.drcode]" in text
    assert load_app_config(path) == new
    save_config(path, old, new)  # and back
    assert load_app_config(path) == old and "[bins" not in path.read_text()


def test_the_first_save_copies_the_file_in_use(tmp_path: Path) -> None:
    old, source = load_config(None)
    new = old.model_copy(update={"sim": old.sim.model_copy(update={"parts": 5})})
    target = source.save_path
    save_config(target, new, old, template=source.path)
    text = target.read_text()
    shipped_text = shipped.config_file().read_text()
    assert text.splitlines()[0] == shipped_text.splitlines()[0]  # its comments came along
    assert "parts = 5" in text and text.replace("parts = 5", "parts = 12") == shipped_text
    assert shipped.config_file().read_text() == shipped_text
    config, source = load_config(None)
    assert source.kind == "user" and config == new


def test_relative_paths_of_a_template_elsewhere_are_anchored(tmp_path: Path) -> None:
    template = write_user_config(tmp_path / "a")
    old = load_app_config(template)
    new = old.model_copy(update={"sim": old.sim.model_copy(update={"parts": 3})})
    target = tmp_path / "b" / "config.toml"
    save_config(target, new, old, template=template)
    assert load_app_config(target) == new  # the model is still the one beside the template


def test_a_config_made_in_code_is_saved_whole(tmp_path: Path) -> None:
    from sorter_gui.sim.cell_config import sim_config

    old = sim_config(tmp_path / "jobs.sqlite", parts=4, time_scale=0.1)
    new = old.model_copy(update={"planner": old.planner.model_copy(update={"generations": 7})})
    save_config(tmp_path / "cell.toml", new, old)
    assert load_app_config(tmp_path / "cell.toml") == new
