import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from gpd_viz.collision import ExactChecker
from gpd_viz.ompl_planner import plan
from gpd_viz.robot import READY
from utils import GOAL, wall_scene


def test_rrt_connect_finds_a_valid_path_around_a_wall():
    scene = wall_scene()
    with ExactChecker(scene) as checker:
        assert not checker.check_path(np.stack([READY, GOAL])).valid  # the straight line is blocked
        result = plan(checker, READY, GOAL, time_limit=5.0, seed=1)
        assert result.solved and result.failure is None and result.time_s < 10
        assert np.allclose(result.path[0], READY) and np.allclose(result.path[-1], GOAL)
        assert checker.check_path(result.path).valid


def test_invalid_start_is_reported_not_planned():
    scene = wall_scene()
    with ExactChecker(scene) as checker:
        bad = list(READY)
        bad[3] = 0.5
        result = plan(checker, bad, GOAL, time_limit=1.0)
        assert not result.solved and result.failure.startswith("start invalid: joint limit: panda_joint4")


def test_no_path_within_the_time_limit_is_a_failure():
    with ExactChecker(wall_scene()) as checker:  # each motion check costs more than the limit
        result = plan(checker, READY, GOAL, time_limit=1e-4, seed=0)
        assert not result.solved and result.path is None and "no path found in 0.0001 s" in result.failure


def test_ompl_is_quiet():
    code = (
        f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); from utils import GOAL, wall_scene;"
        "from gpd_viz.collision import ExactChecker; from gpd_viz.ompl_planner import plan;"
        "from gpd_viz.robot import READY;"
        "c = ExactChecker(wall_scene()); r = plan(c, READY, GOAL, time_limit=2.0, seed=1); print(r.solved)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.stdout.strip() == "True", out.stdout + out.stderr
    assert "leaked" not in out.stderr and "Info:" not in out.stdout + out.stderr, out.stderr


class WaitingChecker(ExactChecker):
    """The real checker, waiting 2 ms per check as a process does on a loaded machine: wall-clock time
    passes, this process's CPU time does not."""

    def collision(self, q):
        time.sleep(0.002)
        return super().collision(q)


def test_cpu_clock_budget_is_not_spent_waiting():
    """With the CPU clock the budget counts only this process's work: the waits take the wall clock far past
    it. (The wall-clock run's own overshoot is left unasserted: on a loaded machine one motion check's
    waits and work can take longer than the whole CPU-clock run.)"""
    spent = {}
    with WaitingChecker(wall_scene()) as checker:
        for clock in ("wall", "cpu"):
            wall, cpu = time.perf_counter(), time.process_time()
            result = plan(checker, READY, GOAL, time_limit=0.1, seed=0, simplify=False, clock=clock)
            spent[clock] = (time.perf_counter() - wall, time.process_time() - cpu)
            assert not result.solved  # 0.1 s is far too little for this wall
            unit = "s" if clock == "wall" else "CPU s"
            assert result.failure.startswith(f"no path found in 0.1 {unit} (")
    wall, cpu = spent["cpu"]
    assert 0.1 <= cpu < 0.6 and wall > 3 * cpu
