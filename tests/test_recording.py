"""``app.py --record OUT.rrd --headless``: the recording is read back with Rerun's own tools.

``rerun rrd verify`` checks the file; :class:`rerun.chunk.RrdReader` lists its entities
and the ``diffusion_step`` values each one was logged at. Also the start-up errors that
only the planner side can raise: a wrong checkpoint, a goal that cannot be reached.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from utils import components, steps_per_entity

ROOT = Path(__file__).resolve().parents[1]
RERUN = Path(sys.executable).with_name("rerun")
T = 64  # the shipped checkpoint's diffusion steps


def app(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(ROOT / "app.py"), *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout
    )


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("rrd") / "dresser.rrd"
    result = app("--scene", str(ROOT / "scenes" / "dresser.json"), "--record", str(out), "--headless", "--samples", "2")
    assert result.returncode in (0, 1), result.stderr  # 1: recorded, but stitching found no path
    assert f"wrote {out}" in result.stdout
    return out


@pytest.mark.slow
def test_recording_verifies_and_has_the_documented_entities(recording):
    if RERUN.exists():
        verified = subprocess.run([str(RERUN), "rrd", "verify", str(recording)], capture_output=True, text=True)
        assert verified.returncode == 0, verified.stderr
    steps = steps_per_entity(recording)
    for entity in (
        "/world/obstacles/0_top",
        "/world/robot_joints",
        "/world/goal",
        "/world/plan",
        "/world/diffusion/trajectories",
        "/world/diffusion/best",
        "/world/diffusion/control_points/swept-3cm",
        "/world/diffusion/gradients/swept-3cm",
        "/costs/swept-3cm/min",
        "/costs/swept-3cm/mean",
        "/costs/colliding",
        "/world/stitch/segments",
        "/stitch/events",
    ):
        assert entity in steps, f"{entity} missing; have {sorted(steps)}"
    assert robot_meshes(recording)  # through Rerun's URDF loader, the package:// paths resolved
    for entity in ("/world/diffusion/trajectories", "/costs/swept-3cm/min"):
        assert steps[entity] == set(range(T + 1)), f"{entity}: {sorted(steps[entity])}"


def robot_meshes(path: Path) -> list[str]:
    """The robot's visual geometries that hold a mesh (an Asset3D blob): none when the loader found no files."""
    found = components(path)
    return [e for e, v in found.items() if "/visual_geometries/" in e and v.get("Asset3D:blob")]


@pytest.mark.slow
def test_the_iiwas_meshes_are_found_from_the_recordings_urdf_copy(tmp_path):
    """The iiwa's URDF names its meshes relative to itself (meshes/link_0.obj): the copy the recorder gives
    Rerun's loader names them in full, or the recording had no robot."""
    out = tmp_path / "iiwa.rrd"
    result = app(
        "--scene", str(ROOT / "scenes" / "iiwa_dresser.json"), "--record", str(out), "--headless", "--samples", "2"
    )
    assert f"wrote {out}" in result.stdout, result.stderr
    meshes = robot_meshes(out)
    assert {f"lbr_iiwa_link_{k}" for k in range(8)} <= {e.split("/")[-2] for e in meshes}, meshes


def by_step(path: Path, entity: str, component: str) -> dict[int, list]:
    """One entity's component in the recording, by diffusion_step."""
    from rerun.chunk import RrdReader

    rows: dict[int, list] = {}
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        if str(chunk.entity_path) == entity and component in batch.schema.names:
            rows.update(zip(batch.column("diffusion_step").to_pylist(), batch.column(component).to_pylist()))
    return rows


@pytest.mark.slow
def test_every_sample_has_entities_of_its_own_hidden_in_the_blueprint(recording):
    """Rerun's visibility toggles can show one sample: its polygon, path, arrows and cost at every step,
    the same figures as the whole batch's entities."""
    import numpy as np
    from rerun.chunk import RrdReader

    steps = steps_per_entity(recording)
    for sample in (0, 1):
        for layer in ("control_points", "trajectory", "gradients"):
            entity = f"/world/samples/swept-3cm/{sample}/{layer}"
            assert steps.get(entity) == set(range(T + 1)), f"{entity}: {sorted(steps.get(entity, ()))}"
        assert steps.get(f"/costs/samples/swept-3cm/{sample}") == set(range(T + 1))
    batch = by_step(recording, "/world/diffusion/trajectories", "LineStrips3D:strips")
    own = by_step(recording, "/world/samples/swept-3cm/1/trajectory", "LineStrips3D:strips")
    for t in (T, T // 2, 0):
        np.testing.assert_allclose(own[t][0], batch[t][1])
    # Two samples: the guide's min and mean cost are theirs.
    costs = [by_step(recording, f"/costs/samples/swept-3cm/{n}", "Scalars:scalars") for n in (0, 1)]
    least = by_step(recording, "/costs/swept-3cm/min", "Scalars:scalars")
    mean = by_step(recording, "/costs/swept-3cm/mean", "Scalars:scalars")
    for t in (T, 0):
        pair = [costs[0][t][0], costs[1][t][0]]
        assert np.isclose(min(pair), least[t][0], rtol=1e-5) and np.isclose(np.mean(pair), mean[t][0], rtol=1e-5)
    (store,) = RrdReader(recording).blueprints()
    hidden = [
        str(chunk.entity_path)
        for chunk in RrdReader(recording).stream(store=store)
        if "EntityBehavior:visible" in chunk.to_record_batch().schema.names
    ]
    assert len(hidden) == 1 and hidden[0].endswith("/ViewContents/overrides/world/samples/visualizers"), hidden


def test_wrong_checkpoint_exits_2_with_one_line(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_text("not a checkpoint")
    result = app(
        "--scene", str(ROOT / "scenes" / "dresser.json"), "--checkpoint", str(bad), "--port", "8089", timeout=120
    )
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gpd_viz: error: checkpoint:") and "bad.pt" in lines[0], lines


def test_missing_checkpoint_exits_2_with_one_line(tmp_path):
    missing = tmp_path / "none.pt"
    result = app(
        "--scene",
        str(ROOT / "scenes" / "dresser.json"),
        "--checkpoint",
        str(missing),
        "--headless",
        "--record",
        str(tmp_path / "out.rrd"),
        timeout=120,
    )
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        f"gpd_viz: error: {missing}: no polynomial checkpoint; train one with "
        f"`python -m gpd_viz train data/train --out {missing}`"
    ]


def test_unreachable_goal_exits_2_with_the_reason(tmp_path):
    scene = json.loads((ROOT / "scenes" / "dresser.json").read_text())
    scene["goal"] = {"position": [3.0, 0.0, 0.5], "quaternion_xyzw": [1, 0, 0, 0]}
    path = tmp_path / "far.json"
    path.write_text(json.dumps(scene))
    result = app("--scene", str(path), "--headless", "--record", str(tmp_path / "far.rrd"), timeout=120)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gpd_viz: error:") and "goal" in lines[0], lines
    assert not (tmp_path / "far.rrd").exists()


@pytest.mark.slow
def test_fewer_steps_respace_the_schedule(tmp_path):
    out = tmp_path / "short.rrd"
    result = app(
        "--scene",
        str(ROOT / "scenes" / "cubby.json"),
        "--record",
        str(out),
        "--headless",
        "--samples",
        "2",
        "--steps",
        "8",
    )
    assert result.returncode in (0, 1), result.stderr
    assert steps_per_entity(out)["/world/diffusion/trajectories"] == set(range(9))


def test_record_needs_headless():
    result = app("--record", "x.rrd", timeout=60)
    assert result.returncode == 2 and "--headless and --record go together" in result.stderr


def test_bad_sampler_levers_exit_2_with_one_line(tmp_path):
    out = tmp_path / "x.rrd"
    dresser = str(ROOT / "scenes" / "dresser.json")
    result = app("--scene", dresser, "--headless", "--record", str(out), "--late-updates", "0", timeout=120)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        "gpd_viz: error: late updates must be >= 1 and refine steps >= 0, got 0 and 32"
    ]


def test_record_refuses_a_folder_and_a_path_under_a_file(tmp_path):
    a_file = tmp_path / "file"
    a_file.write_text("")
    for out, message in (
        (tmp_path, f"a folder; give the file to write, e.g. {tmp_path / 'run.rrd'}"),
        (a_file / "x.rrd", f"cannot write there ({a_file} is a file, not a folder)"),
    ):
        result = app("--scene", str(ROOT / "scenes" / "dresser.json"), "--headless", "--record", str(out), timeout=120)
        assert result.returncode == 2
        assert result.stderr.strip().splitlines() == [f"gpd_viz: error: --record {out}: {message}"]


def test_a_goal_out_of_reach_is_named_with_its_file(tmp_path):
    data = json.loads((ROOT / "scenes" / "dresser.json").read_text())
    data["goal"] = {"position": [5.0, 5.0, 5.0], "quaternion_xyzw": [1.0, 0.0, 0.0, 0.0]}
    scene, out = tmp_path / "far.json", tmp_path / "x.rrd"
    scene.write_text(json.dumps(data))
    result = app("--scene", str(scene), "--headless", "--record", str(out), timeout=300)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1, result.stderr
    assert lines[0].startswith(f"gpd_viz: error: {scene}: goal: no IK solution for panda_hand at position [5.0"), lines
    assert not out.exists()


def test_a_prior_for_another_robot_exits_2_before_the_recording(tmp_path):
    out, iiwa = tmp_path / "x.rrd", ROOT / "checkpoints" / "gpd_iiwa.pt"
    dresser = str(ROOT / "scenes" / "dresser.json")
    result = app("--scene", dresser, "--headless", "--record", str(out), "--checkpoint", str(iiwa), timeout=120)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"gpd_viz: error: {iiwa}: a prior for pybullet_data:kuka"), lines
    assert "but the scene's robot panda.urdf has joints panda_joint1" in lines[0] and not out.exists()


def test_held_box_moves_with_the_hand(tmp_path):
    """A scene with a held box: the box has its own entity, posed at every waypoint of the plan."""
    from rerun.chunk import RrdReader

    out = tmp_path / "holding.rrd"
    result = app(
        "--scene",
        str(ROOT / "scenes" / "cubby_holding.json"),
        "--record",
        str(out),
        "--headless",
        "--samples",
        "2",
        "--steps",
        "4",
    )
    assert result.returncode in (0, 1), result.stderr
    waypoints = {}
    for chunk in RrdReader(out).stream():
        batch = chunk.to_record_batch()
        if "waypoint" in batch.schema.names:
            waypoints.setdefault(str(chunk.entity_path), set()).update(batch.column("waypoint").to_pylist())
    held, joints = waypoints.get("/world/held/0_held_box"), waypoints.get("/world/robot_joints")
    assert held and held == joints, (sorted(waypoints), held, joints)
    assert "/world/held/0_held_box" in steps_per_entity(out)


@pytest.mark.slow
def test_every_robot_frame_has_a_transform_path_to_the_world(recording):
    """The 3D view's target frame is tf#/world: the URDF's link frames must reach it through the logged
    frame-to-frame transforms (else the viewer reports "No transform path" and draws nothing there)."""
    parent: dict[str, str] = {}
    frames: set[str] = set()
    for entity in components(recording).values():
        for parents, children in zip(
            entity.get("Transform3D:parent_frame", []), entity.get("Transform3D:child_frame", [])
        ):
            for p, c in zip(parents, children):
                assert parent.setdefault(c, p) == p, f"{c} has two parents: {parent[c]} and {p}"
        for batch in entity.get("CoordinateFrame:frame", []):
            frames.update(batch)
    assert "panda_hand" in frames, sorted(frames)
    for frame in frames:
        path = [frame]
        while path[-1] in parent and len(path) < 50:
            path.append(parent[path[-1]])
        assert path[-1] == "tf#/world", f"{frame}: the chain {' -> '.join(path)} does not reach tf#/world"


@pytest.mark.slow
def test_the_blueprint_lays_out_the_debugging_views(recording):
    from rerun.chunk import RrdReader

    stores = RrdReader(recording).blueprints()
    assert len(stores) == 1, f"{len(stores)} blueprints in the recording"
    store = stores[0]
    views = {}
    for entity in components(recording, store).values():
        if "ViewBlueprint:class_identifier" in entity:
            views[entity["ViewBlueprint:space_origin"][0][0]] = entity["ViewBlueprint:class_identifier"][0][0]
        if "TimePanelBlueprint:timeline" in entity:
            assert entity["TimePanelBlueprint:timeline"] == [["diffusion_step"]]
    assert views == {
        "/world": "3D",
        "/costs/swept-3cm": "TimeSeries",
        "/costs/colliding": "TimeSeries",
        "/stitch": "TextLog",
    }, views
    targets = [
        e["SpatialInformation:target_frame"]
        for e in components(recording, store).values()
        if "SpatialInformation:target_frame" in e
    ]
    assert targets == [[["tf#/world"]]], targets


def test_a_pose_outside_the_limits_is_recorded_where_it_is(tmp_path):
    """A sample out of its joint limits is drawn as sampled, not clamped onto the limit (its verdict says it
    is out): joint 1 at 3.3 rad, past its 2.9671 rad limit, is logged as that rotation about z, with no warning."""
    import warnings

    import numpy as np
    from rerun.chunk import RrdReader

    from gpd_viz.costs import PRESETS
    from gpd_viz.planners import Context
    from gpd_viz.scene import load_scene
    from gpd_viz.viz.recorder import ROBOT_JOINTS, Recorder

    angles = [0.0, 3.3, -3.3]
    path = np.zeros((len(angles), 7))
    path[:, 0] = angles
    out = tmp_path / "out_of_limits.rrd"
    with Context.build(load_scene(ROOT / "scenes" / "dresser.json")) as context, warnings.catch_warnings():
        warnings.simplefilter("error")
        with Recorder(out, context, PRESETS["1g"]) as recorder:
            recorder.log_plan(path)
    link1 = {}  # waypoint -> joint 1's rotation
    for chunk in RrdReader(out).stream():
        batch = chunk.to_record_batch()
        if str(chunk.entity_path) == "/" + ROBOT_JOINTS and "waypoint" in batch.schema.names:
            rows = zip(
                batch.column("waypoint").to_pylist(),
                *(batch.column(f"Transform3D:{name}").to_pylist() for name in ("child_frame", "quaternion")),
            )
            link1.update({k: q[0] for k, child, q in rows if child == ["panda_link1"]})
    link1 = [link1[k] for k in sorted(link1)]
    expected = [[0.0, 0.0, np.sin(a / 2), np.cos(a / 2)] for a in angles]  # xyzw about the joint's z axis
    np.testing.assert_allclose(link1, expected, atol=1e-6)


def pair_runs(context, runs):
    """(part, planner, seed) -> PairedRuns of 2 samples and 4 steps each, planned here."""
    from gpd_viz.costs import PRESETS
    from gpd_viz.planners import PLANNERS, Options, diffusion_steps
    from gpd_viz.viz.history import frame_from_step
    from gpd_viz.viz.recorder import PairedRun

    paired = []
    for part, planner, seed in runs:
        guides = PRESETS[PLANNERS[planner].preset]
        steps = diffusion_steps(PLANNERS[planner], context, Options(samples=2, seed=seed, steps=4), guides)
        paired.append(PairedRun(part, f"{planner}, seed {seed}", guides, [frame_from_step(context, s) for s in steps]))
    return tuple(paired)


@pytest.mark.slow
def test_a_pair_recording_holds_both_runs_in_two_views_side_by_side(tmp_path):
    """The app's Save with a run in *Compare with*: one file, each run's entities under its own part, one 3D
    view per run that leaves the other run out, and each guide's min cost of both runs in one plot."""
    import numpy as np

    from gpd_viz.planners import Context
    from gpd_viz.scene import load_scene
    from gpd_viz.viz.recorder import write_pair

    with Context.build(load_scene(ROOT / "scenes" / "dresser.json")) as context:
        runs = pair_runs(context, (("run_2", "gpd", 0), ("run_1", "gpd-7g", 1)))
        path = write_pair(tmp_path / "pair.rrd", context, runs)
    verified = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(path)], capture_output=True)
    assert verified.returncode == 0, verified.stderr.decode()[-2000:]
    steps = steps_per_entity(path)
    for run in runs:
        assert steps[f"/world/{run.part}/diffusion/best"] == set(range(5))
        assert steps[f"/costs/{run.part}/colliding"] == set(range(5))
        best = by_step(path, f"/world/{run.part}/diffusion/best", "LineStrips3D:strips")
        np.testing.assert_allclose(best[0][0], run.frames[-1].paths[run.frames[-1].best], rtol=1e-5)
    assert len([e for e in steps if e.startswith("/costs/run_1/") and e.endswith("/min")]) == 7
    assert [e for e in steps if e.startswith("/costs/run_2/") and e.endswith("/min")] == ["/costs/run_2/swept-3cm/min"]
    assert "/world/diffusion/best" not in steps  # nothing of either run outside its part

    from rerun.chunk import RrdReader

    (store,) = RrdReader(path).blueprints()
    views = [e for e in components(path, store).values() if "ViewBlueprint:class_identifier" in e]
    spatial = [v["ViewBlueprint:display_name"][0][0] for v in views if v["ViewBlueprint:class_identifier"] == [["3D"]]]
    assert sorted(spatial) == ["gpd, seed 0", "gpd-7g, seed 1"], spatial
    queries = {str(e["ViewContents:query"]): e for e in components(path, store).values() if "ViewContents:query" in e}
    assert any("- /world/run_1/**" in q and "- /world/run_2/samples/**" in q for q in queries), list(queries)
    assert any("- /world/run_2/**" in q and "- /world/run_1/samples/**" in q for q in queries), list(queries)
    assert any("/costs/run_2/swept-3cm/min" in q and "/costs/run_1/swept-3cm/min" in q for q in queries), list(queries)
