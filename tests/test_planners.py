"""Planners registry, judging and the benchmark, on real held-out problems with the shipped prior."""

import dataclasses
import json

import numpy as np
import pytest
import torch

from conftest import ROOT, SCENES
from gpd_viz import cli
from gpd_viz.bench import Record, format_tables, run_problem, summary_rows
from gpd_viz.costs import PRESETS, Preset
from gpd_viz.diffusion.checkpoint import load_checkpoint, save_checkpoint
from gpd_viz.diffusion.denoiser import Space
from gpd_viz.evaluation import jerk, judge, path_length
from gpd_viz.importers import Problem, load_problems
from gpd_viz.planners import (
    PLANNERS,
    Context,
    DiffusionPlanner,
    Options,
    ProblemError,
    diffusion_steps,
    gaussian_polynomials,
    get_planner,
    load_model,
    stitch_candidates,
)
from gpd_viz.scene import JointGoal, load_scene

FAST = Options(samples=4, gaussian_samples=200)


@pytest.fixture(scope="module")
def tabletop():
    problem = load_problems(SCENES / "heldout" / "tabletop")[0]
    with Context.build(problem.scene) as context:
        yield problem, context


@pytest.mark.parametrize("name", ["pd", "gpd", "gpd-7g", "gpds", "pds", "gs", "waypoint", "rrt-connect"])
def test_every_planner_returns_a_path_from_start_to_goal(tabletop, name):
    _, context = tabletop
    plan = PLANNERS[name].run(context, FAST)
    assert plan.failure is None, plan.failure
    assert np.allclose(plan.path[0], context.start) and np.allclose(plan.path[-1], context.goal, atol=1e-6)
    assert plan.time_total_s > 0 and plan.time_total_s >= plan.time_denoise_s + plan.time_stitch_s - 1e-6
    if name in ("gpds", "pds", "gs", "rrt-connect"):  # stitched and sampling-based paths are judged valid
        assert judge(context, plan.path) is None


def test_stitching_candidates_are_the_last_five_steps(tabletop):
    _, context = tabletop
    steps = list(diffusion_steps(PLANNERS["gpd-7g"], context, FAST))
    assert [s.t for s in steps] == list(range(64, -1, -1))
    candidates, final = stitch_candidates(steps)
    assert candidates.shape == (5 * 7 * 4, 50, 7)
    assert torch.equal(candidates[-28:], steps[-1].q.flatten(0, 1))
    assert final.tolist() == [False] * (4 * 28) + [True] * 28


def test_gpds_keeps_a_free_gpd_answer_as_it_is(tabletop):
    """The roll-out starts from the best final sample: when gpd's answer is free, gpds returns it unchanged
    (not a noisier sample of an earlier step that happens to cost less)."""
    _, context = tabletop
    gpd, gpds = PLANNERS["gpd"].run(context, FAST), PLANNERS["gpds"].run(context, FAST)
    assert judge(context, gpd.path) is None  # this problem's gpd answer is free
    assert [s.kind for s in gpds.stitching.segments] == ["candidate"]
    assert np.array_equal(gpds.path, gpd.path)


def test_guidance_scale_zero_is_the_prior(tabletop):
    _, context = tabletop
    prior = list(diffusion_steps(PLANNERS["pd"], context, FAST))[-1].x
    unguided = list(diffusion_steps(PLANNERS["gpd"], context, dataclasses.replace(FAST, scale=0.0)))[-1].x
    guided = list(diffusion_steps(PLANNERS["gpd"], context, FAST))[-1].x
    assert torch.allclose(prior, unguided, atol=1e-5) and not torch.allclose(prior, guided, atol=1e-3)


def test_gaussian_polynomials_are_pinned_and_within_limits():
    lower, upper = -torch.ones(7), torch.ones(7)
    start, goal = torch.full((7,), -0.5), torch.full((7,), 0.9)
    alpha = gaussian_polynomials(start, goal, 500, 1.0, lower, upper, torch.Generator().manual_seed(0))
    assert alpha.shape == (500, 7, 8)
    assert torch.equal(alpha[..., 0], start.expand(500, 7)) and torch.equal(alpha[..., -1], goal.expand(500, 7))
    assert alpha.min() >= -1 and alpha.max() <= 1 and alpha[..., 1:-1].std() > 0.3


def test_judge_names_what_is_wrong(tabletop):
    _, context = tabletop
    line = np.linspace(context.start, context.goal, 30)
    assert judge(context, None) == "no path"
    assert "does not begin at the start" in judge(context, line[1:])
    assert "misses the goal by" in judge(context, np.concatenate([line, line[-1:] + 0.05]))
    assert "non-finite" in judge(context, np.where(np.arange(30)[:, None] == 3, np.nan, line))
    # the straight line in joint space runs through the table or a box here
    plan = PLANNERS["rrt-connect"].run(context, FAST)
    assert judge(context, plan.path) is None
    wild = np.array(line)
    wild[15, 1] = 1.76  # shoulder far forward and down: into the table
    assert judge(context, wild).startswith("waypoint ")


def test_pose_goals_are_judged_by_the_pose():
    scene = load_scene(SCENES / "tabletop.json")  # a pose goal
    with Context.build(scene) as context:
        assert not isinstance(scene.goal, JointGoal)
        path = PLANNERS["rrt-connect"].run(context, FAST).path
        assert judge(context, path) is None
        off = np.concatenate([path, path[-1:] + np.array([0, 0, 0, 0, 0, 0, 0.5])])  # wrist turned 29 degrees
        assert "misses the goal pose" in judge(context, off)


def test_path_length_and_jerk():
    line = np.linspace(np.zeros(7), np.ones(7), 20)
    assert path_length(line) == pytest.approx(np.sqrt(7))
    assert jerk(line) == pytest.approx(0, abs=1e-6)
    corner = np.concatenate([line, line[-1] + np.linspace(0, 1, 20)[1:, None] * np.eye(7)[0]])
    smooth = np.stack([np.sin(np.linspace(0, np.pi / 2, 50))] * 7, axis=1)
    assert jerk(corner) > 10 * jerk(smooth) > 0


def _records(problem, names, options=FAST):
    return list(run_problem(problem, [get_planner(n) for n in names], options))


def test_invalid_problem_is_a_failure_for_every_planner():
    scene = load_scene(SCENES / "dresser.json")
    bad = dataclasses.replace(scene, start=(0.0, 1.7, 0.0, -0.1, 0.0, 1.0, 0.0))  # into the floor / dresser
    records = _records(Problem("bad", "colliding_start", bad), ["gpd", "rrt-connect"])
    assert [r.planner for r in records] == ["gpd", "rrt-connect"]
    assert all(not r.success and r.failure.startswith("invalid problem: start") for r in records)
    with pytest.raises(ProblemError, match="start"):
        Context.build(bad)
    assert "1 invalid problem(s) left out: colliding_start" in format_tables(records)


def test_planner_errors_and_nan_are_recorded_and_the_run_goes_on(tmp_path, tabletop):
    problem, _ = tabletop
    model, config, norm, card = load_checkpoint(ROOT / "checkpoints" / "gpd_panda.pt")
    state = {k: torch.full_like(v, float("nan")) if v.is_floating_point() else v for k, v in model.state_dict().items()}
    nan_path = save_checkpoint(tmp_path / "nan.pt", state, config, norm, card)
    options = dataclasses.replace(FAST, checkpoints={"polynomial": nan_path, "waypoint": tmp_path / "none.pt"})
    records = _records(problem, ["gpd", "waypoint", "rrt-connect"], options)
    assert "SamplerError" in records[0].failure and "non-finite" in records[0].failure
    assert "FileNotFoundError" in records[1].failure and "none.pt" in records[1].failure
    assert records[2].success


def test_a_prior_for_another_robot_is_refused_by_name(tmp_path, tabletop):
    problem, _ = tabletop
    model, config, norm, card = load_checkpoint(ROOT / "checkpoints" / "gpd_panda.pt")
    iiwa = {"urdf": "kuka_iiwa/model.urdf", "joints": [f"lbr_iiwa_joint_{i}" for i in range(1, 8)]}
    path = save_checkpoint(tmp_path / "iiwa.pt", model.state_dict(), config, norm, {**card, "robot": iiwa})
    options = dataclasses.replace(FAST, checkpoints={"polynomial": path})
    (record,) = _records(problem, ["gpd"], options)
    assert "iiwa.pt: a prior for kuka_iiwa/model.urdf (joints lbr_iiwa_joint_1" in record.failure
    assert "but the scene's robot panda.urdf has joints panda_joint1" in record.failure


def test_the_default_prior_follows_a_prepared_robot(tmp_path):
    from gpd_viz.planners.models import CHECKPOINTS, DEFAULT_CHECKPOINTS, checkpoint_for

    iiwa = load_scene(SCENES / "iiwa_dresser.json")
    assert checkpoint_for(Space.POLYNOMIAL, robot=iiwa.robot) == CHECKPOINTS / "gpd_iiwa.pt"
    assert checkpoint_for(Space.WAYPOINT, robot=iiwa.robot) == DEFAULT_CHECKPOINTS[Space.WAYPOINT]  # none shipped
    assert (
        checkpoint_for(Space.POLYNOMIAL, robot=load_scene(SCENES / "dresser.json").robot)
        == (DEFAULT_CHECKPOINTS[Space.POLYNOMIAL])
    )
    panda = tmp_path / "panda_prior.pt"
    panda.write_bytes((CHECKPOINTS / "gpd_panda.pt").read_bytes())
    given = dataclasses.replace(FAST, checkpoints={Space.POLYNOMIAL: panda})
    assert checkpoint_for(Space.POLYNOMIAL, given, iiwa.robot) == panda  # a given prior is used as given
    (record,) = _records(Problem("iiwa", "iiwa_dresser", iiwa), ["gpd"], given)
    assert f"leave out --checkpoint for its shipped prior, {CHECKPOINTS / 'gpd_iiwa.pt'}" in record.failure


def test_summary_counts_success_and_times():
    def rec(planner, ok, t):
        return Record(
            planner=planner,
            set="s",
            problem=f"p{t}",
            success=ok,
            time_denoise_s=t,
            time_stitch_s=0.0,
            time_total_s=t,
            path_length=1.0 if ok else None,
            jerk=5.0 if ok else None,
            failure=None if ok else "x",
            seed=0,
            replay=None,
        )

    rows = summary_rows([rec("a", True, 1.0), rec("a", False, 3.0), rec("a", True, 2.0), rec("b", True, 4.0)])["s"]
    assert rows[0][:5] == ("a", "3", "66.7", "20.8-93.9", "2.000") and rows[0][-1] == "5"
    assert rows[1][:3] == ("b", "1", "100.0")


def test_bench_command_writes_records(tmp_path, capsys):
    out = tmp_path / "bench" / "run.json"
    code = cli.main(
        [
            "bench",
            "--problems",
            str(SCENES / "heldout" / "cubby"),
            "--limit",
            "2",
            "--planners",
            "pd,rrt-connect",
            "--samples",
            "4",
            "--json",
            str(out),
            "-q",
        ]
    )
    assert code == 0
    records = json.loads(out.read_text())["records"]
    assert len(records) == 4 and {r["planner"] for r in records} == {"pd", "rrt-connect"}
    keys = {
        "planner",
        "set",
        "problem",
        "success",
        "time_denoise_s",
        "time_stitch_s",
        "time_total_s",
        "path_length",
        "jerk",
        "failure",
        "seed",
        "replay",
    }
    assert all(set(r) == keys for r in records)
    assert all(r["success"] for r in records if r["planner"] == "rrt-connect")
    printed = capsys.readouterr().out
    assert "### cubby" in printed and "| rrt-connect | 2 | 100.0 |" in printed


@pytest.mark.parametrize(
    "args, message",
    [
        (["--planners", "gpd,magic"], "unknown planner 'magic'"),
        (["--limit", "0"], "--limit must be positive"),
        (["--waypoint-checkpoint", "/nonexistent/w.pt", "--planners", "waypoint"], "no waypoint checkpoint"),
        (["--json", "/proc/forbidden/out.json"], "cannot write"),
    ],
)
def test_bench_bad_options(capsys, args, message):
    code = cli.main(["bench", "--problems", str(SCENES / "cubby.json"), "-q", *args])
    assert code == 2 and message in capsys.readouterr().err


def test_paper_tables_from_records(tmp_path):
    def rec(planner, s, problem, ok):
        return Record(
            planner=planner,
            set=s,
            problem=problem,
            success=ok,
            time_denoise_s=0.5,
            time_stitch_s=0.1,
            time_total_s=0.7,
            path_length=2.0 if ok else None,
            jerk=9.0 if ok else None,
            failure=None if ok else "collides",
            seed=0,
            replay=None,
        )

    records = [
        rec("gpd", "a", "1", True),
        rec("gpd", "a", "2", False),
        rec("gpd", "b", "1", True),
        rec("rrt", "a", "1", True),
        dataclasses.replace(rec("rrt", "b", "9", False), failure="invalid problem: x"),
    ]
    path = tmp_path / "r.json"
    path.write_text(json.dumps({"records": [r.to_dict() for r in records]}))
    from gpd_viz.bench import paper_tables, read_records

    text = paper_tables(read_records(path))
    assert "| planner | a (n=2) | b (n=1) | all |" in text
    assert "| gpd | 50 [9-91] | 100 [21-100] | 66.7 [20.8-93.9] |" in text
    assert "| rrt | 100 [21-100] | - | 100.0 [20.7-100.0] |" in text
    assert "| gpd | 0.500 | 0.100 | 0.700 | 0.700 | 2.000 | 9 |" in text


def test_a_misspelt_space_or_preset_fails_where_it_is_written():
    with pytest.raises(ValueError, match="planner 'x': preset must be one of 1g, 7g, got '3g'"):
        DiffusionPlanner("x", "", preset="3g")
    with pytest.raises(ValueError, match="planner 'x': space must be one of polynomial, waypoint, got 'joint'"):
        DiffusionPlanner("x", "", space="joint")
    with pytest.raises(ValueError, match="space must be one of polynomial, waypoint, got 'polynomal'"):
        load_model("polynomal")
    assert PRESETS["7g"] is PRESETS[Preset.SEVEN_GUIDES] and PLANNERS["gpd-7g"].preset == "7g"
    assert {p.space for p in PLANNERS.values()} == {"polynomial", "waypoint", None}
