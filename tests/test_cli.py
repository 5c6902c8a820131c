import json
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT, SCENES, benchmarks_or_skip
from utils import VALID


def run(*args):
    result = subprocess.run(
        [sys.executable, "-m", "gpd_viz", *args, "-q"], capture_output=True, text=True, cwd=ROOT, timeout=600
    )
    return result.returncode, result.stdout, result.stderr


def test_check_bundled_scenes():
    code, out, err = run("check", *(str(SCENES / f"{n}.json") for n in ("dresser", "tabletop", "cubby")))
    assert code == 0, out + err
    assert out.strip().splitlines()[-1] == "valid: 3/3"
    assert "Traceback" not in err and "pybullet build time" not in out


def write(tmp_path, name, data):
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


def test_check_reports_bad_problems_and_goes_on(tmp_path):
    colliding = dict(
        VALID, obstacles=[{"type": "sphere", "name": "ball", "position": [0.307, 0.0, 0.59], "radius": 0.1}]
    )
    out_of_limits = dict(VALID, goal={"joints": [0, 0, 0, 0.5, 0, 1.6, 0.785]})
    write(tmp_path, "a_ok.json", VALID)
    write(tmp_path, "b_collides.json", colliding)
    write(tmp_path, "c_limits.json", out_of_limits)
    (tmp_path / "d_broken.json").write_text("{")
    write(tmp_path, "e_negative.json", dict(VALID, obstacles=[dict(VALID["obstacles"][2], radius=-1)]))
    code, out, err = run("check", str(tmp_path))
    lines = out.strip().splitlines()
    assert code == 1 and lines[-1] == "valid: 1/5", out
    assert any("b_collides" in line and "start: " in line and "collides with obstacle 'ball'" in line for line in lines)
    assert any("c_limits" in line and "goal: joint limit: panda_joint4 = 0.5000" in line for line in lines)
    assert "d_broken.json: invalid JSON" in err and "d_broken" not in out  # errors go to stderr, as elsewhere
    assert "e_negative.json: obstacles[0].radius: must be positive" in err
    assert "Traceback" not in err


def test_check_goes_on_past_a_bad_link_and_a_too_deep_file(tmp_path):
    """A field only the robot judges (goal.link) and JSON nested past the parser's depth are per-file errors."""
    write(tmp_path, "a_ok.json", VALID)
    bad_link = {"position": [0.5, 0, 0.4], "quaternion_xyzw": [1, 0, 0, 0], "link": "nolink"}
    write(tmp_path, "b_link.json", dict(VALID, goal=bad_link))
    (tmp_path / "c_deep.json").write_text("[" * 100_000)
    code, out, err = run("check", str(tmp_path))
    assert code == 1 and out.strip().splitlines()[-2:] == [f"{tmp_path.name}: 1/2 valid", "valid: 1/3"], out + err
    assert f"error: {tmp_path / 'b_link.json'}: goal.link: no link 'nolink'" in err
    assert f"error: {tmp_path / 'c_deep.json'}: invalid JSON: nested too deeply" in err
    assert "Traceback" not in err


def test_check_goes_on_past_a_robot_pybullet_cannot_load(tmp_path):
    """The Panda's URDF copied without its meshes: pybullet refuses it; check names it and goes on."""
    import pybullet_data

    from gpd_viz.robot import SPHERES_FILE

    urdf = tmp_path / "panda.urdf"
    urdf.write_text((Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf").read_text())
    write(tmp_path, "a_ok.json", VALID)
    write(tmp_path, "b_meshless.json", dict(VALID, robot={"urdf": str(urdf), "spheres": str(SPHERES_FILE)}))
    code, out, err = run("check", str(tmp_path))
    assert code == 1 and out.strip().splitlines()[-1] == "valid: 1/2", out + err
    assert f"error: {tmp_path / 'b_meshless.json'}: {urdf}: pybullet cannot load this URDF" in err
    assert "Traceback" not in err


def test_check_missing_path_is_one_clear_line():
    code, out, err = run("check", "no/such/place")
    assert code == 1 and "error: no/such/place: no such file or folder" in err
    assert out.strip().splitlines()[-1] == "valid: 0/1" and "Traceback" not in err


def test_unreachable_pose_goal_is_reported(tmp_path):
    far = dict(VALID, goal={"position": [1.5, 0.0, 0.3], "quaternion_xyzw": [1, 0, 0, 0]})
    code, out, _ = run("check", str(write(tmp_path, "far.json", far)))
    assert code == 1 and "goal: no IK solution for panda_hand" in out


@pytest.mark.slow
def test_check_motionbenchmaker():
    code, out, err = run("check", str(benchmarks_or_skip() / "motionbenchmaker"))
    lines = out.strip().splitlines()
    good, total = map(int, lines[-1].removeprefix("valid: ").split("/"))
    assert total == 300 and good >= 297, out
    # the one goal beyond a joint limit is reported as such
    assert any("table_pick_panda/0049" in line and "joint limit: panda_joint4" in line for line in lines)


def app(*args, cwd=ROOT):
    result = subprocess.run(
        [sys.executable, "-m", "gpd_viz", "app", *args], capture_output=True, text=True, cwd=cwd, timeout=600
    )
    return result.returncode, result.stdout, result.stderr


def test_app_command_names_a_scene_it_cannot_find_and_lists_the_bundled_ones(tmp_path):
    code, out, err = app("--scene", "dreser", "--headless", "--record", str(tmp_path / "out.rrd"), cwd=tmp_path)
    assert code == 2 and out == ""
    assert err.splitlines() == [
        "gpd_viz: error: dreser: no such file, nor a bundled scene; "
        "bundled: cubby, cubby_holding, dresser, iiwa_dresser, tabletop"
    ]
    assert not (tmp_path / "out.rrd").exists()


def test_app_command_refuses_options_that_do_not_go_together(tmp_path):
    code, _, err = app("--record", str(tmp_path / "out.rrd"))
    assert code == 2 and err.splitlines()[-1] == "gpd-viz app: error: --headless and --record go together"
    code, out, _ = app("--help")
    assert code == 0 and "{gpd,gpd-7g,pd,waypoint}" in out and "GPD_VIZ_CHECKPOINTS" in out


@pytest.mark.parametrize(
    "args, message",
    [
        (["--robot", "{tmp}/norobot"], "{tmp}/norobot/robot.json not found: prepare the robot"),
        (
            ["--out", "{tmp}/file.json/ts"],
            "--out {tmp}/file.json/ts: cannot write there ({tmp}/file.json is a file, not a folder)",
        ),
        (["--time-limit", "nan"], "--time-limit must be positive, got nan"),
        (["--families", ","], "--families ',' names no family; choose from tabletop, cubby"),
    ],
)
def test_testset_refuses_bad_options_before_writing(tmp_path, capsys, args, message):
    from gpd_viz.cli import main

    (tmp_path / "file.json").write_text("{}")
    argv = ["testset", "--out", f"{tmp_path}/ts", "--per-family", "1", "-q", *(a.format(tmp=tmp_path) for a in args)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {message.format(tmp=tmp_path)}") and len(err.splitlines()) == 1, err
    assert not (tmp_path / "ts").exists()
