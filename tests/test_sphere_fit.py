"""The collision-sphere fit (``python -m gpd_viz.sphere_fit``): it remakes the shipped sphere model, holds
its bounds on any URDF's meshes, and names what is wrong with a URDF it cannot fit."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pybullet_data
import pytest
import trimesh

from gpd_viz import cli
from gpd_viz.robot import FINE_SPHERES_FILE, SPHERES_FILE, panda_urdf_path
from gpd_viz.sphere_fit import (
    EXCESS,
    clusters,
    collision_hulls,
    excess_of,
    fit_obstacle_spheres,
    fit_robot,
    fit_self_spheres,
    format_report,
    report,
)

DATA = Path(pybullet_data.getDataPath())


@pytest.mark.slow
def test_the_fit_remakes_the_shipped_spheres_of_a_link():
    """The fingers' spheres, fitted again from the URDF's collision mesh, are the shipped ones (to their 5 digits)."""
    coarse, fine = json.loads(SPHERES_FILE.read_text()), json.loads(FINE_SPHERES_FILE.read_text())
    hull = collision_hulls(panda_urdf_path())["panda_leftfinger"]
    for want, fitted in [
        (coarse["self_spheres"]["panda_leftfinger"], fit_self_spheres(hull, 2)),
        (coarse["obstacle_spheres"]["panda_leftfinger"], fit_self_spheres(hull, 2)),
        (fine["obstacle_spheres"]["panda_leftfinger"], fit_obstacle_spheres(hull)),
    ]:
        for (centre, radius), sphere in zip(fitted, want, strict=True):
            np.testing.assert_allclose(centre, sphere["center"], atol=5e-6)
            assert radius == pytest.approx(sphere["radius"], abs=5e-6)


@pytest.mark.parametrize(
    "urdf, link", [("kuka_iiwa/model.urdf", "lbr_iiwa_link_7"), ("xarm/xarm6_robot.urdf", "link6")]
)
def test_obstacle_spheres_of_other_robots_cover_their_hulls_within_the_bound(urdf, link):
    """On another robot's mesh: every fresh hull point inside a sphere, no sphere point beyond 1 cm of the hull."""
    hull = collision_hulls(DATA / urdf)[link]
    balls = fit_obstacle_spheres(hull)
    points = np.concatenate([hull.vertices, trimesh.sample.sample_surface(hull, 5000, seed=7)[0]])
    c, r = np.stack([b[0] for b in balls]), np.array([b[1] for b in balls])
    assert (np.linalg.norm(points[:, None] - c[None], axis=-1) - r).min(1).max() <= 1e-4
    assert excess_of(hull, balls) <= EXCESS + 1e-4
    labels = clusters(balls)
    assert len(labels) == len(balls) and sorted(set(labels)) == list(range(max(labels) + 1))


@pytest.mark.slow
def test_a_small_excess_is_met_where_no_interior_ball_reaches_the_surface():
    """At 5 mm, some surface points of the Panda's base are out of every interior candidate's reach: they get
    balls of their own, and the cover still holds every fresh hull point within the bound."""
    hull = collision_hulls(panda_urdf_path())["panda_link0"]
    balls = fit_obstacle_spheres(hull, excess=0.005)
    points = np.concatenate([hull.vertices, trimesh.sample.sample_surface(hull, 5000, seed=7)[0]])
    c, r = np.stack([b[0] for b in balls]), np.array([b[1] for b in balls])
    assert (np.linalg.norm(points[:, None] - c[None], axis=-1) - r).min(1).max() <= 1e-4
    assert excess_of(hull, balls) <= 0.005 + 1e-4


def test_the_report_names_every_link_and_its_counts(tmp_path):
    """A two-link URDF of boxes' meshes: one line per link, sphere counts as fitted."""
    mesh = tmp_path / "cube.obj"
    trimesh.creation.box((0.1, 0.1, 0.2)).export(mesh)
    urdf = tmp_path / "two.urdf"
    urdf.write_text(
        '<robot name="two"><link name="a"><collision><geometry><mesh filename="cube.obj"/></geometry></collision>'
        '</link><link name="b"><collision><origin xyz="0 0 0.3"/><geometry><mesh filename="cube.obj" '
        'scale="0.5 0.5 0.5"/></geometry></collision></link></robot>'
    )
    sets = fit_robot(urdf)
    rows = report(urdf, sets)
    assert [r.link for r in rows] == ["a", "b"]
    assert all(r.obstacle_excess <= EXCESS + 1e-4 for r in rows)
    assert rows[0].obstacle_spheres == len(sets["obstacle"]["a"]) and rows[1].self_spheres == len(sets["self"]["b"])
    text = format_report(rows)
    assert text.splitlines()[1].split()[0] == "a" and text.splitlines()[-1].startswith("total")


def test_bad_urdfs_are_named(tmp_path):
    with pytest.raises(ValueError, match="no link 'panda_link99' with a collision mesh"):
        fit_robot(panda_urdf_path(), self_counts={"panda_link99": 2})
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot><link")
    with pytest.raises(ValueError, match="broken.urdf: cannot read the URDF"):
        collision_hulls(broken)
    bare = tmp_path / "bare.urdf"
    bare.write_text('<robot name="bare"><link name="a"/></robot>')
    with pytest.raises(ValueError, match="bare.urdf: no link has a collision mesh"):
        collision_hulls(bare)
    missing = tmp_path / "missing.urdf"
    missing.write_text(
        '<robot><link name="a"><collision><geometry><mesh filename="nope.obj"/></geometry></collision></link></robot>'
    )
    with pytest.raises(ValueError, match="link 'a': cannot load collision mesh .*nope.obj"):
        collision_hulls(missing)


@pytest.mark.parametrize("excess", [-0.01, 0.0, 0.0005, float("nan"), float("inf"), 5.0])
def test_an_excess_the_fit_cannot_meet_is_refused_before_fitting(excess, tmp_path):
    """At or under the spheres' pad no candidate covers a point, and the fit would never end; past 0.1 m the
    spheres stand for another arm. Both the fit and `robot prepare` refuse it before any work."""
    with pytest.raises(ValueError, match=rf"--excess: must be more than 0.0005 and at most 0.1 m .*got {excess}"):
        fit_robot(panda_urdf_path(), excess)
    code = cli.main(["robot", "prepare", str(panda_urdf_path()), "--out", str(tmp_path / "r"), "--excess", str(excess)])
    assert code == 2 and not (tmp_path / "r").exists()


def test_the_fit_command_reports_bad_input_in_one_line(tmp_path):
    def fit(*args: str) -> subprocess.CompletedProcess:
        command = [sys.executable, "-m", "gpd_viz.sphere_fit", *args]
        return subprocess.run(command, capture_output=True, text=True, timeout=120)

    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot><link")
    for args, words in (
        ([str(broken), "--out", str(tmp_path / "s.json")], f"error: {broken}: cannot read the URDF"),
        ([str(panda_urdf_path()), "--out", str(tmp_path), "--excess", "0.01"], f"error: --out {tmp_path}: a folder"),
        ([str(panda_urdf_path()), "--out", str(tmp_path / "s.json"), "--excess", "nan"], "error: --excess: must be"),
    ):
        done = fit(*args)
        assert done.returncode == 2 and done.stderr.startswith(words) and "Traceback" not in done.stderr, done.stderr
