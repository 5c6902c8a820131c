"""Opening what the benchmark opens: MoveIt requests, problem sets and robometrics files, clear errors for
anything else, and a bench failure's replay command, run headless, failing alike (the problems opened in the
app in a browser: ``tests/browser/test_open_problems_page.py``)."""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys

import pytest

from conftest import ROOT, SCENES, benchmarks_or_skip
from gpd_viz import cli
from gpd_viz.bench import read_run
from gpd_viz.exit_codes import EXIT_USAGE
from gpd_viz.importers import find_problem, load_problems, open_problem
from gpd_viz.scene import SceneError
from utils import START_TIMEOUT, free_port

CUBBY = SCENES / "heldout" / "cubby"


def moveit_set(name: str = "bookshelf_small_panda"):
    return benchmarks_or_skip() / "motionbenchmaker" / name


def run_app(*args: str, timeout: float = START_TIMEOUT) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    return subprocess.run(
        [sys.executable, str(ROOT / "app.py"), *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


# ----------------------------------------------------------------------------- naming one problem


def test_a_request_opens_its_own_problem_among_those_beside_it():
    request = moveit_set() / "request0002.yaml"
    selection = open_problem(request)
    assert selection.problem.name == "0002" and selection.problem.scene.source == str(request)
    assert len(selection.problems) == 100 and not selection.skipped
    assert [p.name for p in load_problems(request)] == ["0002"]  # bench and check read it too


def test_problem_keys_name_index_and_set():
    root = benchmarks_or_skip() / "motionbenchmaker"
    problems = load_problems(root)
    assert problems[find_problem(problems, "box_panda/0007", str(root))].id == "box_panda/0007"
    assert find_problem(problems, "12", str(root)) == 12
    with pytest.raises(SceneError, match=r"'0007' names 3 problems \(bookshelf_small_panda/0007, box_panda/0007"):
        find_problem(problems, "0007", str(root))
    robometrics = benchmarks_or_skip() / "robometrics" / "demo_set.yaml"
    selection = open_problem(robometrics, "bookshelf_small_panda/0003")
    assert selection.problem.name == "0003" and selection.problem.key == "bookshelf_small_panda/0003"


def test_bad_problem_key_lists_names():
    with pytest.raises(SceneError) as e:
        open_problem(CUBBY, "cubby_9999")
    assert str(e.value).startswith(f"{CUBBY}: --problem: no problem 'cubby_9999'; choose a name (cubby_0000, ")
    n = len(list(CUBBY.glob("*.json")))
    assert f"({n} in all)) or an index 0-{n - 1}" in str(e.value)


# ----------------------------------------------------------------------------- bad input at start-up


def test_what_cannot_be_read_is_named_with_what_is_wrong(tmp_path):
    binary = tmp_path / "problems.yaml"
    binary.write_bytes(b"\xff\xfe\x00")
    lonely = tmp_path / "lonely"
    lonely.mkdir()
    shutil.copy(moveit_set() / "request0001.yaml", lonely)
    cases = [
        (binary, "not UTF-8 text (byte 0)"),
        (moveit_set() / "scene0001.yaml", "a MoveIt PlanningScene holds no start or goal; open its request0001.yaml"),
        (lonely / "request0001.yaml", "no matching PlanningScene file scene0001.yaml"),
        (SCENES / "dresser.txt", "file not found"),
    ]
    for path, message in cases:
        with pytest.raises(SceneError) as e:
            open_problem(path)
        assert str(e.value) == f"{path}: {message}"


def test_app_rejects_what_it_cannot_read_in_one_line(tmp_path):
    notes = tmp_path / "notes.txt"
    notes.write_text("not a problem")
    formats = "a scene .json, a MoveIt requestNNNN.yaml (its sceneNNNN.yaml beside it), a robometrics .yaml"
    headless = ["--headless", "--record", str(tmp_path / "out.rrd")]
    cases = [
        ((notes,), [], f"not a problem file; expected {formats}, or a folder of these"),
        ((notes,), headless, f"not a problem file; expected {formats}, or a folder of these"),
        ((CUBBY, "--problem", "nope"), [], "--problem: no problem 'nope'; choose a name (cubby_0000, cubby_0001"),
    ]
    for (path, *more), mode, message in cases:
        result = run_app("--scene", str(path), *more, "--port", str(free_port()), *mode)
        lines = result.stderr.strip().splitlines()
        assert result.returncode == EXIT_USAGE, result.stderr
        assert len(lines) == 1 and lines[0].startswith(f"gpd_viz: error: {path}: ") and message in lines[0], lines
    assert not (tmp_path / "out.rrd").exists()


# ----------------------------------------------------------------------------- replaying a bench failure


@pytest.mark.slow
def test_bench_failure_replays_headless_with_the_same_failure(tmp_path, capsys):
    """Two diffusion steps of four samples: the best final sample collides, the same way every time."""
    robometrics = benchmarks_or_skip() / "robometrics" / "demo_set.yaml"
    out = tmp_path / "run.json"
    args = [
        "bench",
        "--problems",
        str(CUBBY),
        str(robometrics),
        "--limit",
        "2",
        "--planners",
        "gpd",
        "--refine-steps",
        "1",
    ]
    code = cli.main([*args, "--samples", "4", "--steps", "2", "--seed", "5", "--json", str(out), "-q"])
    assert code == 0
    printed = capsys.readouterr().out
    records, _ = read_run(out)
    failed = [r for r in records if not r.success]
    assert {r.set for r in failed} == {"cubby", "demo_set/bookshelf_small_panda"}, records
    assert all(r.replay is None for r in records if r.success)
    # one JSON problem and one robometrics problem (a pose goal, its IK seeded as bench seeded it)
    for r in (failed[0], failed[-1]):
        assert f"{r.set}/{r.problem} gpd (seed {r.seed}): {r.failure}\n    {r.replay}\n" in printed
        command = shlex.split(r.replay)
        assert command[:4] == ["python", "-m", "gpd_viz", "app"] and command[command.index("--seed") + 1] == str(r.seed)
        assert command[command.index("--refine-steps") + 1] == "1"  # the run's sampler, replayed
        rrd = tmp_path / f"{r.problem}.rrd"
        result = run_app(*command[4:], "--headless", "--record", str(rrd), timeout=300)
        assert result.returncode in (0, 1), result.stderr
        assert f"gpd_viz: as bench judges gpd: {r.failure}\n" in result.stdout, (r, result.stdout)
        assert rrd.stat().st_size > 0
