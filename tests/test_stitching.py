import numpy as np
import pytest

from gpd_viz.collision import ExactChecker
from gpd_viz.ompl_planner import plan
from gpd_viz.robot import READY
from gpd_viz.smoothing import resample
from gpd_viz.stitching import Segment, SegmentKind, StitchAttempt, WindowCheck, stitch, stitch_steps
from utils import GOAL, wall_scene


def test_stitching_repairs_the_cheapest_colliding_candidate():
    with ExactChecker(wall_scene()) as checker:
        straight = np.linspace(READY, GOAL, 50)  # cheapest, but through the wall
        detour = resample(plan(checker, READY, GOAL, time_limit=5.0, seed=3).path, 50)
        candidates = np.stack([straight, detour])
        result = stitch(checker, candidates, costs=np.array([0.0, 1.0]))
        assert result.success, result.failure
        kinds = [s.kind for s in result.segments]
        assert "stitch" in kinds and result.segments[0].candidate == 0
        assert any(s.kind == "candidate" and s.candidate == 1 for s in result.segments) or kinds[-1] == "stitch"
        path = result.path
        assert np.allclose(path[0], READY) and np.allclose(path[-1], GOAL)
        assert checker.check_path(path).valid
        assert any(not c.valid for c in result.checks) and result.attempts[-1].success


def test_stitch_steps_stream_records_and_report_failure():
    with ExactChecker(wall_scene()) as checker:
        straight = np.linspace(READY, GOAL, 50)
        steps = stitch_steps(checker, straight[None], np.zeros(1))
        records = []
        try:
            while True:
                records.append(next(steps))
        except StopIteration as done:
            result = done.value
        assert not result.success and "nothing to stitch to" in result.failure
        assert all(isinstance(r, (WindowCheck, StitchAttempt, Segment)) for r in records)
        assert isinstance(records[-1], Segment) or not records[-1].valid


def test_the_search_for_a_target_stays_within_the_stitch_budget():
    """Every waypoint of the other candidates is out of the joint limits, so the nearest-first scan for a
    target would go through all 4,999 x 49 of them; the budget stops it, and says so."""
    with ExactChecker(wall_scene()) as checker:
        straight = np.linspace(READY, GOAL, 50)
        beyond = straight + np.array([10.0, 0, 0, 0, 0, 0, 0])
        candidates = np.concatenate([straight[None], np.repeat(beyond[None], 4999, axis=0)])
        costs = np.r_[0.0, np.ones(4999)]
        result = stitch(checker, candidates, costs, time_limit=0.02)
        assert not result.success and result.failure == "stitching took over 0.02 s"
        assert result.attempts == [] and result.time_s < 0.5
        unbounded = stitch(checker, candidates[:50], costs[:50], time_limit=60.0)  # the scan, run to its end
        assert unbounded.failure == "no stitch from candidate 0 at waypoint 5 (0 attempts)", unbounded.failure


def test_free_candidate_is_one_segment():
    with ExactChecker(wall_scene()) as checker:
        detour = resample(plan(checker, READY, GOAL, time_limit=5.0, seed=3).path, 50)
        result = stitch(checker, detour[None], np.zeros(1))
        assert result.success and [s.kind for s in result.segments] == ["candidate"]
        assert result.segments[0].first == 0 and result.segments[0].last == 49


def test_segment_kinds_and_their_fields_are_checked():
    path = np.zeros((2, 7))
    assert Segment("stitch", path).kind is SegmentKind.STITCH and Segment("stitch", path).kind == "stitch"
    with pytest.raises(ValueError, match="segment kind must be one of candidate, stitch, got 'stich'"):
        Segment("stich", path)
    with pytest.raises(ValueError, match="a candidate segment needs first, last"):
        Segment(SegmentKind.CANDIDATE, path, candidate=0)
    with pytest.raises(ValueError, match="a stitch segment has no candidate, first or last"):
        Segment(SegmentKind.STITCH, path, candidate=0, first=0, last=1)
