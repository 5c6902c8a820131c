"""The benchmark at scale: workers, resuming, crashes recorded, Wilson intervals, empty sets, hard sets."""

import dataclasses
import json
import os
import shlex
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from conftest import ROOT, SCENES
from gpd_viz import cli
from gpd_viz.bench import (
    Record,
    format_tables,
    make_tasks,
    paper_tables,
    read_run,
    replay_command,
    resume_run,
    run_options,
    run_tasks,
    success_by_budget,
    success_cell,
    wilson,
    write_run,
)
from gpd_viz.diffusion.denoiser import Space
from gpd_viz.importers import load_problems
from gpd_viz.planners import DEFAULT_CHECKPOINTS, Options, Planner, get_planner
from utils import xarm6_scene

CUBBY = SCENES / "heldout" / "cubby"


# ----------------------------------------------------------------------------- intervals and tables


@pytest.mark.parametrize(
    "k, n, lo, hi",
    [
        (5, 10, 0.236593, 0.763407),  # the textbook example
        (0, 10, 0.0, 0.277533),
        (10, 10, 0.722467, 1.0),
        (41, 42, 0.876788, 0.995785),  # 97.6 % on 42 problems: +-6 points is not +-1
        (81, 263, 0.255289, 0.366210),
    ],
)
def test_wilson_interval_known_values(k, n, lo, hi):
    assert wilson(k, n) == pytest.approx((lo, hi), abs=1e-6)


def test_wilson_bad_input():
    for k, n in ((0, 0), (3, 2), (-1, 4)):
        with pytest.raises(ValueError, match="successes <= n"):
            wilson(k, n)
    assert success_cell(0, 0) == ("-", "-") and success_cell(2, 3) == ("66.7", "20.8-93.9")


def rec(planner, s, problem, ok, t=1.0, failure=None):
    return Record(
        planner=planner,
        set=s,
        problem=problem,
        success=ok,
        time_denoise_s=0.0,
        time_stitch_s=0.0,
        time_total_s=t,
        path_length=1.0 if ok else None,
        jerk=5.0 if ok else None,
        failure=None if ok else failure or "collides",
        seed=0,
        replay=None,
    )


def test_set_without_valid_problem_is_reported():
    records = [
        rec("pd", "a", "1", True),
        rec("pd", "a", "2", False),
        rec("pd", "b", "1", False, failure="invalid problem: start collides"),
        rec("pd", "b", "2", False, failure="invalid problem: goal beyond limits"),
    ]
    text = format_tables(records)
    assert "### b\n\nno valid problem: nothing to rate" in text and "2 invalid problem(s) left out: 1, 2" in text
    paper = paper_tables(records)
    assert "| planner | a (n=2) | b (n=0) | all |" in paper and "| pd | 50 [9-91] | - | 50.0 [9.5-90.5] |" in paper
    assert "b: no valid problem (2 invalid), not rated" in paper
    only_invalid = paper_tables(records[2:])  # no valid problem anywhere: reported, nothing divided by zero
    assert "| pd | - | - |" in only_invalid and "b: no valid problem" in only_invalid


def test_success_by_budget_is_an_anytime_curve():
    records = [
        rec("a", "s", "1", True, 0.5),
        rec("a", "s", "2", True, 2.0),
        rec("a", "s", "3", False, 9.0),
        rec("a", "s", "4", False, failure="invalid problem: x"),
    ]
    curve = success_by_budget(records, np.array([0.1, 0.5, 1.0, 2.0, 100.0]))["a"]
    assert curve.tolist() == pytest.approx([0, 1 / 3, 1 / 3, 2 / 3, 2 / 3])


def test_seeds_count_within_a_set_so_growing_one_keeps_the_others():
    cubby, dresser = load_problems(CUBBY)[:3], load_problems(SCENES / "heldout" / "dresser")[:2]
    small = make_tasks(cubby[:2] + dresser, ["pd"], seed=10)
    grown = make_tasks(cubby + dresser, ["pd"], seed=10)
    seeds = {(t.problem.set, t.problem.name): t.seed for t in grown}
    assert all(seeds[(t.problem.set, t.problem.name)] == t.seed for t in small)
    assert [t.seed for t in grown] == [10, 11, 12, 10, 11]
    done = [("cubby", cubby[0].name, "pd", 10), ("dresser", dresser[1].name, "pd", 11)]
    assert [(t.problem.name, t.planners) for t in make_tasks(cubby + dresser, ["pd"], 10, done)] == [
        (cubby[1].name, ("pd",)),
        (cubby[2].name, ("pd",)),
        (dresser[0].name, ("pd",)),
    ]


# ----------------------------------------------------------------------------- workers and crashes


class Dies(Planner):
    def run(self, context, options):
        os._exit(3)  # the worker process dies without a word


class Hangs(Planner):
    def run(self, context, options):
        time.sleep(3600)


class Raises(Planner):
    def run(self, context, options):
        raise RuntimeError("boom")


def resolve(name: str) -> Planner:
    """Real planners plus two that crash; module level so that spawned workers import it."""
    if name == "die":
        return Dies("die", "kills its process")
    if name == "boom":
        return Raises("boom", "raises")
    if name == "hang":
        return Hangs("hang", "never returns")
    return get_planner(name)


def key(r: dict | Record) -> tuple:
    r = r if isinstance(r, dict) else r.to_dict()
    return (r["set"], r["problem"], r["planner"], r["seed"])


def test_crashing_planner_and_dying_worker_are_recorded_and_the_run_goes_on():
    problems = load_problems(CUBBY)[:2]
    tasks = make_tasks(problems, ["boom", "die", "rrt-connect"], seed=0)
    records = list(run_tasks(tasks, Options(rrt_time=10.0), workers=2, resolve=resolve))
    by = {(r.problem, r.planner): r for r in records}
    assert len(records) == 6 and len(by) == 6
    for p in problems:
        assert by[(p.name, "boom")].failure == "error: RuntimeError: boom"
        assert by[(p.name, "die")].failure == "error: worker died (exit code 3)"
        # the planner after the dead one was never run on that problem: recorded as failed too
        assert by[(p.name, "rrt-connect")].failure == "error: worker died (exit code 3)"
    tasks = make_tasks(problems, ["rrt-connect", "die"], seed=0)
    records = list(run_tasks(tasks, Options(rrt_time=10.0), workers=2, resolve=resolve))
    assert sorted((r.problem, r.planner, r.success) for r in records) == sorted(
        [(p.name, "rrt-connect", True) for p in problems] + [(p.name, "die", False) for p in problems]
    )


def test_hung_worker_is_killed_after_the_plan_timeout_and_the_run_goes_on():
    problems = load_problems(CUBBY)[:2]
    tasks = make_tasks(problems, ["hang", "rrt-connect"], seed=0)
    t0 = time.monotonic()
    records = list(run_tasks(tasks, Options(rrt_time=10.0), workers=2, resolve=resolve, plan_timeout=20.0))
    assert time.monotonic() - t0 < 120  # not the hour the planner sleeps
    by = {(r.problem, r.planner): r for r in records}
    assert len(records) == 4 and len(by) == 4
    for p in problems:  # the planner after the hung one never ran on that problem: failed as well
        for planner in ("hang", "rrt-connect"):
            assert by[(p.name, planner)].failure == "error: worker hung (no result in 20 s), killed"
    with pytest.raises(ValueError, match="plan timeout must be positive"):
        run_tasks(tasks, Options(), workers=2, plan_timeout=0)


def bench(tmp_path, *args, name="run.json"):
    out = tmp_path / name
    code = cli.main(
        [
            "bench",
            "--problems",
            str(CUBBY),
            "--planners",
            "pd,rrt-connect",
            "--samples",
            "4",
            "--rrt-time",
            "10",
            "--json",
            str(out),
            "-q",
            *args,
        ]
    )
    assert code == 0
    return json.loads(out.read_text())["records"]


def test_two_workers_give_the_records_of_one(tmp_path):
    one = bench(tmp_path, "--limit", "2", name="one.json")
    two = bench(tmp_path, "--limit", "2", "--workers", "2", name="two.json")
    assert sorted(map(key, one)) == sorted(map(key, two)) and len(one) == 4
    by = {key(r): r for r in two}
    for r in one:
        other = by[key(r)]
        assert (r["success"], r["failure"]) == (other["success"], other["failure"])
        if r["planner"] == "pd":  # same seed, one thread each: the same sample
            assert r["path_length"] == pytest.approx(other["path_length"], rel=1e-9)


def test_resumed_run_skips_what_it_has(tmp_path, capsys):
    first = bench(tmp_path, "--limit", "1")
    assert len(first) == 2 and {r["seed"] for r in first} == {0}
    capsys.readouterr()
    second = bench(tmp_path, "--limit", "2")
    assert "2 of 4 plans were there already; ran 2" in capsys.readouterr().err
    assert len(second) == 4 and second[:2] == first  # kept as they were, not run again
    assert sorted(map(key, second)) == sorted({key(r) for r in second})


def test_other_options_do_not_resume(tmp_path, capsys):
    bench(tmp_path, "--limit", "1")
    code = cli.main(
        [
            "bench",
            "--problems",
            str(CUBBY),
            "--limit",
            "1",
            "--planners",
            "pd",
            "--samples",
            "8",
            "--rrt-time",
            "10",
            "--json",
            str(tmp_path / "run.json"),
            "-q",
        ]
    )
    assert code == 2 and "written with other options (samples: 4 there, 8 here)" in capsys.readouterr().err


def test_cpu_clock_is_kept_with_the_records_and_a_wall_clock_run_does_not_resume_it(tmp_path, capsys):
    records = bench(tmp_path, "--limit", "1", "--clock", "cpu")
    data = json.loads((tmp_path / "run.json").read_text())
    assert data["options"]["clock"] == "cpu" and all(r["success"] for r in records)
    assert (
        cli.main(
            [
                "bench",
                "--problems",
                str(CUBBY),
                "--limit",
                "1",
                "--planners",
                "pd,rrt-connect",
                "--samples",
                "4",
                "--rrt-time",
                "10",
                "--json",
                str(tmp_path / "run.json"),
                "-q",
            ]
        )
        == 2
    )
    assert "clock: cpu there, wall here" in capsys.readouterr().err


def test_killed_run_loses_nothing_it_finished(tmp_path):
    out = tmp_path / "run.json"
    command = [
        sys.executable,
        "-m",
        "gpd_viz",
        "bench",
        "--problems",
        str(CUBBY),
        "--limit",
        "4",
        "--planners",
        "rrt-connect",
        "--rrt-time",
        "10",
        "--json",
        str(out),
        "-q",
    ]
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    process = subprocess.Popen(command, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and process.poll() is None:
        if out.exists() and len(json.loads(out.read_text())["records"]) >= 1:
            break
        time.sleep(0.05)
    process.send_signal(signal.SIGKILL)
    process.wait()
    kept = json.loads(out.read_text())["records"]
    assert 1 <= len(kept) <= 4
    result = subprocess.run(
        [*command, "--workers", "2"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600
    )
    assert result.returncode == 0, result.stderr
    if len(kept) < 4:
        assert f"{len(kept)} of 4 plans were there already; ran {4 - len(kept)}" in result.stderr
    final = json.loads(out.read_text())["records"]
    assert final[: len(kept)] == kept and sorted(map(key, final)) == sorted({key(r) for r in final})
    assert len(final) == 4


def test_ray_address_without_ray_is_a_clear_error(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # as if it were not installed
    code = cli.main(
        ["bench", "--problems", str(CUBBY), "--limit", "1", "--planners", "rrt-connect", "--ray-address", "local", "-q"]
    )
    assert code == 2 and "Ray is not installed; pip install 'gpd_viz[ray]'" in capsys.readouterr().err


@pytest.mark.slow
def test_ray_local_cluster_runs_the_tasks(tmp_path):
    ray = pytest.importorskip("ray")
    try:
        records = bench(tmp_path, "--limit", "1", "--ray-address", "local")
    finally:
        ray.shutdown()  # the cluster lives in this process: a later --ray-address would join it
    assert sorted(r["planner"] for r in records) == ["pd", "rrt-connect"]
    assert all(r["failure"] is None or not r["failure"].startswith("error") for r in records)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--workers", "0"], "--workers must be positive"),
        (["--steps", "0"], "--steps must be positive"),
        (["--steps", "1000"], "more than the polynomial model's"),
        (["--device", "bogus"], "--device 'bogus': expected auto, cpu, cuda or cuda:N"),
        (["--workers", "2", "--plan-timeout", "inf"], "--plan-timeout must be positive and finite, got inf"),
        (["--workers", "2", "--plan-timeout", "nan"], "--plan-timeout must be positive and finite, got nan"),
        (["--rrt-time", "-1"], "--rrt-time must be positive and finite, got -1.0"),
        (["--rrt-time", "nan"], "--rrt-time must be positive and finite, got nan"),
    ],
)
def test_bench_bad_scale_options(capsys, args, message):
    code = cli.main(["bench", "--problems", str(CUBBY), "--limit", "1", "--planners", "gpd", "-q", *args])
    assert code == 2 and message in capsys.readouterr().err


@pytest.mark.skipif(torch.cuda.is_available(), reason="CUDA is there")
def test_bench_without_cuda_refuses_device_cuda(capsys):
    code = cli.main(["bench", "--problems", str(CUBBY), "--planners", "gpd", "--device", "cuda", "-q"])
    assert code == 2 and capsys.readouterr().err == "error: --device cuda: CUDA is not available here\n"


def test_bench_refuses_a_problem_file_it_cannot_read_before_planning(tmp_path, capsys):
    (tmp_path / "ok.json").write_text((SCENES / "dresser.json").read_text())
    (tmp_path / "malformed.json").write_text('{"obstacles": ')
    out = tmp_path / "run.json"
    code = cli.main(["bench", "--problems", str(tmp_path), "--planners", "rrt-connect", "--json", str(out), "-q"])
    captured = capsys.readouterr()
    assert code == 2 and captured.err.startswith(f"error: {tmp_path / 'malformed.json'}: invalid JSON"), captured.err
    assert captured.out == "" and not out.exists()  # no plan run, so no table that leaves the file out


def test_bench_refuses_a_prior_for_another_robot_before_planning(tmp_path, capsys):
    out = tmp_path / "run.json"
    iiwa = ROOT / "checkpoints" / "gpd_iiwa.pt"
    argv = ["--problems", str(CUBBY), "--planners", "rrt-connect,gpd", "--checkpoint", str(iiwa), "--json", str(out)]
    code = cli.main(["bench", *argv, "--limit", "1", "-q"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith(f"error: {iiwa}: a prior for pybullet_data:kuka_iiwa/model.urdf (joints "), err
    assert "but the scene's robot panda.urdf has joints panda_joint1" in err and not out.exists()


def test_ray_address_without_a_cluster_is_a_clear_error(capsys, monkeypatch):
    ray = pytest.importorskip("ray")
    ray.shutdown()  # a cluster that another test left in this process would be joined, not refused
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    argv = ["--problems", str(CUBBY), "--limit", "1", "--planners", "rrt-connect", "--ray-address", "auto", "-q"]
    assert cli.main(["bench", *argv]) == 2
    err = capsys.readouterr().err
    assert "error: --ray-address auto: cannot connect (Could not find any running Ray instance" in err, err


def test_bench_refuses_problems_of_two_robots(tmp_path, capsys):
    (tmp_path / "dresser.json").write_text((SCENES / "dresser.json").read_text())
    xarm6 = xarm6_scene(tmp_path)  # beside its sphere file, which is no problem file: the scenes named one by one
    problems = [str(tmp_path / "dresser.json"), str(xarm6)]
    code = cli.main(["bench", "--problems", *problems, "--planners", "rrt-connect", "-q"])
    err = capsys.readouterr().err
    assert code == 2 and "the problems are for 2 robots (" in err and "xarm6_robot.urdf: 1" in err, err
    assert "bench one at a time" in err


def test_resume_from_a_file_that_is_not_bench_records(tmp_path, capsys):
    bad = tmp_path / "x.json"
    bad.write_text(json.dumps({"something": 1}))
    code = cli.main(["bench", "--problems", str(CUBBY), "--planners", "rrt-connect", "--json", str(bad), "-q"])
    assert code == 2 and "not a bench --json file" in capsys.readouterr().err


# ----------------------------------------------------------------------------- hard test sets


@pytest.mark.parametrize(
    "args, message",
    [
        (["--families", "cubby,attic"], "unknown family attic"),
        (["--planner", "prm"], "unknown --planner 'prm'"),
        (["--time-limit", "0"], "--time-limit must be positive"),
    ],
)
def test_testset_bad_options(tmp_path, capsys, args, message):
    code = cli.main(["testset", "--out", str(tmp_path), "--per-family", "1", "-q", *args])
    assert code == 2 and message in capsys.readouterr().err


@pytest.mark.slow
def test_hard_testset_command_proves_and_resumes(tmp_path):
    command = [
        sys.executable,
        "-m",
        "gpd_viz",
        "testset",
        "--out",
        str(tmp_path),
        "--per-family",
        "1",
        "--families",
        "dresser_hard",
        "--time-limit",
        "30",
        "--solvable-only",
        "-q",
    ]
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    result = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0 and "dresser_hard: 1/1 known solvable" in result.stdout, result.stderr
    path = tmp_path / "dresser_hard" / "dresser_hard_0000.json"
    meta = json.loads(path.read_text())["meta"]
    assert meta["solvable"] is True and meta["solvable_by"] == "rrt-connect 30 s" and meta["proof_time_s"] <= 30
    before = path.stat().st_mtime_ns
    again = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and path.stat().st_mtime_ns == before  # kept, not made again


def test_testset_proof_on_the_cpu_clock_says_so(tmp_path):
    from gpd_viz.data.testset import make_test_set

    assert make_test_set(tmp_path, 1, ("tabletop",), 10.0, progress=False, clock="cpu") == {"tabletop": 1}
    meta = json.loads((tmp_path / "tabletop" / "tabletop_0000.json").read_text())["meta"]
    assert meta["solvable_by"] == "rrt-connect 10 s CPU" and meta["proof_time_s"] <= 10
    with pytest.raises(ValueError, match="clock must be one of wall, cpu, got 'gpu'"):
        make_test_set(tmp_path / "x", 1, ("tabletop",), 10.0, progress=False, clock="gpu")


def test_run_options_know_a_checkpoint_by_its_content_not_its_path(tmp_path):
    """A run resumes in another checkout with the same checkpoint, not with another one of the same name."""
    shipped = DEFAULT_CHECKPOINTS[Space.POLYNOMIAL]
    copy = tmp_path / "elsewhere" / shipped.name
    copy.parent.mkdir()
    copy.write_bytes(shipped.read_bytes())
    here = run_options(Options(checkpoints={Space.POLYNOMIAL: shipped}))
    assert run_options(Options(checkpoints={Space.POLYNOMIAL: copy})) == here
    assert here["checkpoints"]["polynomial"].startswith("gpd_panda.pt sha256:")
    copy.write_bytes(shipped.read_bytes() + b"\0")
    assert run_options(Options(checkpoints={Space.POLYNOMIAL: copy})) != here


# ----------------------------------------------------------------------------- record files


def test_records_read_back_as_written_and_a_record_missing_a_field_is_refused(tmp_path):
    records = [rec("gpd", "a", "1", True), dataclasses.replace(rec("gpd", "a", "2", False), replay="python -m x")]
    path = tmp_path / "run.json"
    write_run(path, records, run_options(Options(samples=4)))
    assert read_run(path) == (records, run_options(Options(samples=4)))
    data = json.loads(path.read_text())
    del data["records"][1]["replay"]
    data["records"][1]["note"] = "?"
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=r"run.json: record 1 is not a bench record \(without 'replay', with unknown"):
        read_run(path)
    path.write_text("{not json")
    with pytest.raises(ValueError, match="run.json: not JSON"):
        read_run(path)


@pytest.mark.parametrize(
    "field, value, words",
    [
        ("time_total_s", None, "time_total_s must be a finite number, got null"),
        ("time_total_s", "fast", 'time_total_s must be a finite number, got "fast"'),
        ("time_denoise_s", float("nan"), "time_denoise_s must be a finite number, got NaN"),
        ("success", "yes", 'success must be true or false, got "yes"'),
        ("seed", 1.5, "seed must be a whole number or null, got 1.5"),
        ("planner", 5, "planner must be a string, got 5"),
    ],
)
def test_a_record_field_of_the_wrong_type_is_named_by_tables_and_plot(tmp_path, capsys, field, value, words):
    path = tmp_path / "run.json"
    write_run(path, [rec("gpd", "a", "1", True), rec("gpd", "a", "2", True)], run_options(Options()))
    data = json.loads(path.read_text())
    data["records"][1][field] = value
    path.write_text(json.dumps(data))
    png = tmp_path / "plot.png"
    for command in (["tables", str(path)], ["plot", str(path), "--out", str(png)]):
        assert cli.main(command) == 2
        assert capsys.readouterr().err.strip() == f"error: {path}: record 1: {words}"
    assert not png.exists()


def test_the_committed_records_read_and_their_replays_use_the_entry_point():
    files = sorted((ROOT / "docs" / "bench").rglob("*.json"))
    assert files
    for path in files:
        records, _ = read_run(path)
        replays = [shlex.split(r.replay) for r in records if r.replay is not None]
        assert all(words[:4] == ["python", "-m", "gpd_viz", "app"] for words in replays), path


def test_a_failure_replays_with_the_entry_point_and_the_run_s_options(tmp_path):
    (problem,) = load_problems(SCENES / "dresser.json")
    other = tmp_path / "other.pt"
    options = Options(samples=4, steps=8, checkpoints={Space.POLYNOMIAL: other})
    words = shlex.split(replay_command(problem, "gpds", 7, options))
    assert words[:6] == ["python", "-m", "gpd_viz", "app", "--scene", problem.scene.source]
    assert words[6:] == [
        "--planner",
        "gpd",
        "--seed",
        "7",
        "--samples",
        "4",
        "--steps",
        "8",
        "--late-updates",
        "1",
        "--refine-steps",
        "32",
        "--checkpoint",
        str(other),
    ]
    assert "--planner" not in shlex.split(replay_command(problem, "rrt-connect", 7, options))  # not an app planner
    levers = dataclasses.replace(options, late_updates=3, refine_steps=2)
    words = shlex.split(replay_command(problem, "gpd", 7, levers))
    assert words[words.index("--late-updates") :][:4] == ["--late-updates", "3", "--refine-steps", "2"]
    assert (run_options(levers)["late_updates"], run_options(levers)["refine_steps"]) == (3, 2)
    with pytest.raises(ValueError, match="late updates must be >= 1 and refine steps >= 0, got 0 and 32"):
        Options(late_updates=0)


def test_records_written_before_the_levers_read_as_run_without_them(tmp_path):
    """A file whose options name no levers ran with one update per step and no refinement: resuming it with
    the present defaults (refinement on) is refused, with the levers that it ran with, it goes on."""
    path = tmp_path / "old.json"
    old = {k: v for k, v in run_options(Options()).items() if k not in ("late_updates", "refine_steps")}
    write_run(path, [], old)
    assert read_run(path)[1] == {**old, "late_updates": 1, "refine_steps": 0}
    with pytest.raises(ValueError, match="refine_steps: 0 there, 32 here"):
        resume_run(path, run_options(Options()))
    assert resume_run(path, run_options(Options(refine_steps=0))) == []


def test_a_json_that_cannot_be_written_is_refused_before_the_run(tmp_path):
    a_file = tmp_path / "notes.txt"
    a_file.write_text("")
    with pytest.raises(ValueError, match=f"--json {a_file}/run.json: cannot write there \\({a_file} is a file"):
        resume_run(a_file / "run.json", run_options(Options()))
    with pytest.raises(ValueError, match=f"--json {tmp_path}: a folder; give the file to write, e.g. .*run.json"):
        resume_run(tmp_path, run_options(Options()))
    path = tmp_path / "new" / "run.json"
    assert resume_run(path, run_options(Options())) == [] and path.parent.is_dir() and not list(path.parent.iterdir())


def test_the_benchmark_does_not_import_the_app():
    code = "import sys, gpd_viz.bench; print(sorted(m for m in sys.modules if m.startswith('gpd_viz.viz')))"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0 and result.stdout.strip() == "[]", result.stdout + result.stderr
