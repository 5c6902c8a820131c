"""The package as it is installed: the shipped checkpoints and bundled scenes are package data, found from a
clone as from a wheel installed elsewhere, and ``GPD_VIZ_CHECKPOINTS`` takes the checkpoints from another folder.
.ci/run also records a bundled scene with the installed wheel."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from conftest import ROOT
from gpd_viz.bundled import CHECKPOINTS_ENV, checkpoints_dir, find_scene, scene_names, scenes_dir


def test_in_a_clone_the_package_data_is_the_clone_s_own_folders():
    assert scenes_dir() == ROOT / "scenes" and checkpoints_dir() == ROOT / "checkpoints"
    assert scene_names() == sorted(p.stem for p in (ROOT / "scenes").glob("*.json"))


def test_a_bundled_scene_is_found_by_its_bare_name_and_a_missing_one_lists_them(tmp_path):
    assert find_scene("dresser") == find_scene("dresser.json") == scenes_dir() / "dresser.json"
    held_out = ROOT / "scenes" / "heldout" / "cubby"
    assert find_scene(held_out) == held_out  # a path that exists is itself
    missing = tmp_path / "nope.json"
    assert find_scene(missing) == missing  # a path with a folder: the scene reader says what is wrong
    with pytest.raises(FileNotFoundError) as error:
        find_scene("dreser")
    assert str(error.value) == f"dreser: no such file, nor a bundled scene; bundled: {', '.join(scene_names())}"
    assert "dresser" in scene_names() and "heldout" not in scene_names()


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != CHECKPOINTS_ENV}
    return {**env, "OMP_NUM_THREADS": "1", **extra}


def test_the_checkpoints_env_var_names_the_folder_the_app_loads_from(tmp_path):
    empty = tmp_path / "models"
    empty.mkdir()
    result = subprocess.run(
        [sys.executable, "-m", "gpd_viz", "app", "--headless", "--record", str(tmp_path / "out.rrd")],
        cwd=tmp_path,
        env=_env(**{CHECKPOINTS_ENV: str(empty)}),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 2, result.stdout + result.stderr
    assert result.stderr.startswith(f"gpd_viz: error: {empty / 'gpd_panda.pt'}: no polynomial checkpoint")


def _copy_working_tree(to: Path) -> None:
    """The files of this checkout that git keeps or would keep (no venvs, builds or caches): a clean clone."""
    listed = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        check=True,
    ).stdout.decode()
    for name in filter(None, listed.split("\0")):
        if (ROOT / name).is_file():  # a file deleted but still in the index is listed too
            (to / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, to / name)


@pytest.mark.slow
def test_the_wheel_holds_the_package_and_its_data_and_finds_them_installed_elsewhere(tmp_path):
    """Recording a scene from the installed wheel is .ci/run's: its first run compiles the kernels, minutes."""
    source, wheels, site, elsewhere = (tmp_path / name for name in ("source", "wheels", "site", "elsewhere"))
    _copy_working_tree(source)
    pip = [sys.executable, "-m", "pip", "-q"]
    subprocess.run([*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", wheels, source], check=True)
    (wheel,) = wheels.glob("gpd_viz-*.whl")
    shipped = set(zipfile.ZipFile(wheel).namelist())
    modules = {p.relative_to(source).as_posix() for p in (source / "gpd_viz").rglob("*.py")}
    assert modules - shipped == set(), "modules left out of the wheel: list their package in pyproject.toml"
    data = {f"gpd_viz/checkpoints/{p.name}" for p in (source / "checkpoints").iterdir() if p.suffix in (".pt", ".md")}
    data |= {f"gpd_viz/scenes/{p.name}" for p in (source / "scenes").glob("*.json")}
    data |= {f"gpd_viz/robots/{p.relative_to(source / 'robots').as_posix()}" for p in (source / "robots").glob("*/*")}
    assert "gpd_viz/checkpoints/gpd_panda.pt" in data and data - shipped == set()
    assert not [n for n in shipped if n.startswith("gpd_viz/scenes/") and n.count("/") > 2]  # no benchmark sets

    subprocess.run([*pip, "install", "--no-deps", "--no-index", "--target", site, wheel], check=True)
    elsewhere.mkdir()
    where = "import gpd_viz.bundled as b; print(b.__file__, b.checkpoints_dir(), b.find_scene('dresser'))"
    found = subprocess.run(
        [sys.executable, "-c", where], cwd=elsewhere, env=_env(PYTHONPATH=str(site)), capture_output=True, text=True
    )
    assert found.returncode == 0, found.stderr
    module, checkpoints, dresser = map(Path, found.stdout.split())
    assert module == site / "gpd_viz" / "bundled.py" and (checkpoints / "gpd_panda.pt").is_file()
    assert dresser == site / "gpd_viz" / "scenes" / "dresser.json" and dresser.is_file()
    # A bundled scene of another robot finds that robot's card beside the scenes, installed.
    spheres = "from gpd_viz.bundled import find_scene; from gpd_viz.scene import load_scene; "
    spheres += "print(load_scene(find_scene('iiwa_dresser')).robot.spheres)"
    found = subprocess.run(
        [sys.executable, "-c", spheres], cwd=elsewhere, env=_env(PYTHONPATH=str(site)), capture_output=True, text=True
    )
    assert found.returncode == 0, found.stderr
    assert Path(found.stdout.strip()).resolve() == (site / "gpd_viz" / "robots" / "iiwa" / "spheres.json").resolve()
