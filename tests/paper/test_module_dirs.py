"""A config that names a user's module runs from any working directory, and so do the
configs fracsync derives from it (``run``'s config.toml, ``tune``'s and ``setup``'s files)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from fracsync import ConfigError
from fracsync.experiments._files import write_config
from fracsync.experiments.config import load_toml, resolve_config, with_module_dirs

ROOT = Path(__file__).resolve().parents[2]

PLANT = """experiment = "example2"
[run]
t_final = 0.01
dt = 0.001
settle_time = 0.005
[master]
system = "chen:LuMaster"
[master.params]
order = 0.95
[plant]
system = "chen:ChenSlave"
[plant.params]
order = 0.95
[controller.feedback]
K = [300.0]
order = 0.95
"""


def _fracsync(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(ROOT / "src")  # this tree, and nothing of the project folder
    return subprocess.run(
        [sys.executable, "-m", "fracsync", *args], cwd=cwd, env=env, text=True,
        capture_output=True, timeout=300,
    )  # fmt: skip


@pytest.fixture()
def project(tmp_path: Path) -> Path:
    proj = tmp_path / "proj"
    proj.mkdir()
    shutil.copy(ROOT / "docs" / "examples" / "chen.py", proj / "chen.py")
    (proj / "my_plant.toml").write_text(PLANT)
    return proj


def test_a_derived_config_in_another_folder_finds_the_module(project: Path) -> None:
    # what tune writes as tuned/tuned.toml and setup as its file: the user's tree, re-homed
    src = project / "my_plant.toml"
    tuned = project / "tuned" / "tuned.toml"
    tuned.parent.mkdir()
    tree = with_module_dirs(load_toml(src), str(src), tuned)
    assert tree["module_dirs"] == [".."]
    write_config(tuned, tree)
    elsewhere = project.parent / "elsewhere"
    elsewhere.mkdir()
    done = _fracsync("run", str(tuned), "--out", "out", "--no-figures", cwd=elsewhere)
    assert done.returncode == 0, done.stderr
    # and run's own config.toml runs again from yet another folder
    config = elsewhere / "out" / "config.toml"
    assert "module_dirs" in config.read_text()
    again = _fracsync("run", str(config), "--out", "again", "--no-figures", cwd=project.parent)
    assert again.returncode == 0, again.stderr


def test_without_module_dirs_a_derived_config_elsewhere_is_not_found(project: Path) -> None:
    # the audit's case: the module is beside the original file, not beside the derived one
    (project / "tuned").mkdir()
    shutil.copy(project / "my_plant.toml", project / "tuned" / "tuned.toml")
    # (from the project's parent: `python -m` puts the working directory on sys.path)
    done = _fracsync("run", "proj/tuned/tuned.toml", "--out", "out", "--no-figures",
                     cwd=project.parent)  # fmt: skip
    assert done.returncode == 2 and "cannot import 'chen:" in done.stderr


def test_module_dirs_must_be_folders(project: Path) -> None:
    tree = load_toml(project / "my_plant.toml")
    tree["module_dirs"] = ["nope"]
    with pytest.raises(ConfigError, match=r"key 'module_dirs': 'nope' is not a folder"):
        resolve_config(tree, source=str(project / "my_plant.toml"))
    tree["module_dirs"] = "."
    with pytest.raises(ConfigError, match="module_dirs"):
        resolve_config(tree, source=str(project / "my_plant.toml"))


def test_a_config_naming_no_module_is_written_as_it_is(tmp_path: Path) -> None:
    tree = {"experiment": "example1", "run": {"t_final": 1.0}}
    assert with_module_dirs(tree, str(tmp_path / "a.toml"), tmp_path / "b" / "c.toml") == tree
