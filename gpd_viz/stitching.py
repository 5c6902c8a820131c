"""Stitching diverse samples into one valid path (GPDS).

Candidates are trajectories ``(M, H, 7)`` sharing start and goal (the batch from
the last diffusion steps). The lowest-cost one is rolled out segment by segment,
each checked densely by the exact checker. Where a segment collides, the stitch
target is the closest waypoint further along (toward the goal) on another
candidate whose own window of the next ``window`` segments is free; RRT-Connect
connects to it within a time bound, and the roll-out goes on along that
candidate. The result is a list of labelled segments; given a sphere checker, a
path with stitches is then smoothed (:func:`gpd_viz.smoothing.smooth`): the stitches
are piecewise linear, and each corner is a jerk spike. The free polynomial replaces
the path only if it is less jerky.

:func:`stitch_steps` is a generator of records (window checks, stitch attempts,
segments) for the app and the recorder; :func:`stitch` consumes it.
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from dataclasses import KW_ONLY, dataclass, field

import numpy as np

from .choices import Choice
from .clock import Clock
from .collision import ExactChecker, SphereChecker
from .ompl_planner import plan
from .smoothing import jerk, smooth


class SegmentKind(Choice):
    CANDIDATE = "candidate"  # a stretch of one candidate, its waypoints first..last
    STITCH = "stitch"  # an RRT-Connect path from one candidate to another


@dataclass(frozen=True)
class Segment:
    kind: SegmentKind
    path: np.ndarray  # (K, 7) waypoints, first = the previous segment's last
    _: KW_ONLY
    candidate: int | None = None  # candidate segments only: which candidate, and its waypoints first..last
    first: int | None = None
    last: int | None = None

    def __post_init__(self) -> None:
        kind = SegmentKind.parse(self.kind, "segment kind")
        object.__setattr__(self, "kind", kind)
        unset = [n for n, v in (("candidate", self.candidate), ("first", self.first), ("last", self.last)) if v is None]
        if kind == SegmentKind.CANDIDATE and unset:
            raise ValueError(f"a candidate segment needs {', '.join(unset)}")
        if kind == SegmentKind.STITCH and len(unset) < 3:
            raise ValueError("a stitch segment has no candidate, first or last")


@dataclass(frozen=True, kw_only=True)
class WindowCheck:
    candidate: int
    waypoint: int  # the segment from this waypoint to the next
    valid: bool
    reason: str | None


@dataclass(frozen=True, kw_only=True)
class StitchAttempt:
    from_config: np.ndarray  # (D,)
    target: tuple[int, int]  # (candidate, waypoint)
    success: bool
    time_s: float
    failure: str | None = None


@dataclass(frozen=True, kw_only=True)
class Smoothed:
    path: np.ndarray | None  # (H, 7) the free polynomial that replaces the stitched path, or None (kept)
    degree: int | None  # of that polynomial
    jerk: tuple[float, float | None]  # rad/s^3 of the stitched path and of the free polynomial (None: none)
    time_s: float


@dataclass
class StitchResult:
    success: bool
    segments: list[Segment] = field(default_factory=list)
    checks: list[WindowCheck] = field(default_factory=list)
    attempts: list[StitchAttempt] = field(default_factory=list)
    failure: str | None = None
    time_s: float = 0.0
    smoothed: Smoothed | None = None
    dof: int = 7  # joints of the robot, for the empty path of a stitching without segments

    @property
    def path(self) -> np.ndarray:
        """The stitched path (K, D): segments joined, shared endpoints once."""
        parts = [s.path if k == 0 else s.path[1:] for k, s in enumerate(self.segments)]
        return np.concatenate(parts) if parts else np.zeros((0, self.dof))

    @property
    def final(self) -> np.ndarray:
        """The path to execute: the smoothed one when smoothing found a free polynomial, else :attr:`path`."""
        if self.smoothed is not None and self.smoothed.path is not None:
            return self.smoothed.path
        return self.path


def stitch_steps(
    checker: ExactChecker,
    candidates: np.ndarray,
    costs: np.ndarray,
    window: int = 3,
    local_time: float = 0.3,
    max_attempts: int = 4,
    seed: int = 0,
    time_limit: float = 5.0,
    spheres: SphereChecker | None = None,
    clock: Clock = Clock.WALL,
):
    """Yield WindowCheck, StitchAttempt and Segment records, then (with ``spheres``, on success with at
    least one stitch) one Smoothed record; return a StitchResult (StopIteration.value). ``time_limit`` and
    ``local_time`` are seconds of ``clock``, as are the recorded times."""
    t0 = clock.now()
    candidates = np.asarray(candidates, dtype=np.float64)
    h = candidates.shape[1]
    result = StitchResult(False, dof=candidates.shape[-1])
    verdicts: dict[tuple[int, int], WindowCheck] = {}
    config_verdicts: dict[tuple[int, int], bool] = {}

    def left() -> float:
        """Seconds of the budget left; the failure is said once it is spent."""
        remaining = time_limit - (clock.now() - t0)
        if remaining <= 0 and not result.failure:
            result.failure = f"stitching took over {time_limit:g} {'s' if clock is Clock.WALL else 'CPU s'}"
        return remaining

    def config_free(c: int, w: int) -> bool:  # a target may come up again in a later scan
        if (c, w) not in config_verdicts:
            config_verdicts[(c, w)] = checker.config_problem(candidates[c, w]) is None
        return config_verdicts[(c, w)]

    def segment_check(c: int, k: int) -> WindowCheck:
        if (c, k) not in verdicts:
            v = checker.check_path(candidates[c, k : k + 2])
            verdicts[(c, k)] = WindowCheck(candidate=c, waypoint=k, valid=v.valid, reason=v.reason)
        return verdicts[(c, k)]

    def window_free(c: int, k: int) -> bool:
        return all(segment_check(c, j).valid for j in range(k, min(k + window, h - 1)))

    current, k, first = int(np.argmin(costs)), 0, 0
    while k < h - 1:
        if left() <= 0:
            break
        check = segment_check(current, k)
        result.checks.append(check)
        yield check
        if check.valid:
            k += 1
            continue
        if k > first:  # keep the free stretch rolled out so far
            seg = Segment(
                SegmentKind.CANDIDATE, candidates[current, first : k + 1], candidate=current, first=first, last=k
            )
            result.segments.append(seg)
            yield seg
        target = yield from _stitch_from(
            checker,
            candidates,
            current,
            k,
            config_free,
            window_free,
            left,
            result,
            local_time=local_time,
            max_attempts=max_attempts,
            seed=seed,
            clock=clock,
        )
        if target is None:
            break
        current, k = target
        first = k
    else:
        if first < h - 1 or not result.segments:
            seg = Segment(
                SegmentKind.CANDIDATE, candidates[current, first:], candidate=current, first=first, last=h - 1
            )
            result.segments.append(seg)
            yield seg
        result.success = True
        if spheres is not None and any(seg.kind == SegmentKind.STITCH for seg in result.segments):
            result.smoothed = _smoothed(checker, spheres, result.path, clock)
            yield result.smoothed
    result.time_s = clock.now() - t0
    return result


def _stitch_from(
    checker: ExactChecker,
    candidates: np.ndarray,
    current: int,
    k: int,
    config_free: Callable[[int, int], bool],
    window_free: Callable[[int, int], bool],
    left: Callable[[], float],
    result: StitchResult,
    *,
    local_time: float,
    max_attempts: int,
    seed: int,
    clock: Clock,
) -> Generator[StitchAttempt | Segment, None, tuple[int, int] | None]:
    """Stitch from candidate ``current``'s waypoint ``k`` to a waypoint further along on another candidate
    whose window is free, nearest first: yield each attempt and the stitch that works, and return its target
    (candidate, waypoint); or return None, with ``result.failure`` saying why. The scan and each local
    plan stay within the stitch's budget (``left``: its seconds left)."""
    m, h, _ = candidates.shape
    position = candidates[current, k]
    others = np.delete(np.arange(m), current)
    later = np.arange(k + 1, h)
    if len(others) == 0 or len(later) == 0:
        result.failure = f"candidate {current} collides at waypoint {k} and there is nothing to stitch to"
        return None
    grid = candidates[others][:, later]  # (M-1, L, 7)
    order = np.argsort(np.linalg.norm(grid - position, axis=-1), axis=None)
    tried = 0
    for flat in order:
        remaining = left()
        if remaining <= 0:
            return None
        c, w = int(others[flat // len(later)]), int(later[flat % len(later)])
        if not config_free(c, w) or not window_free(c, w):
            continue
        tried += 1
        budget = min(local_time, remaining)
        local = plan(checker, position, candidates[c, w], budget, seed=seed + len(result.attempts), clock=clock)
        attempt = StitchAttempt(
            from_config=position, target=(c, w), success=local.solved, time_s=local.time_s, failure=local.failure
        )
        result.attempts.append(attempt)
        yield attempt
        if local.solved:
            seg = Segment(SegmentKind.STITCH, local.path)
            result.segments.append(seg)
            yield seg
            return c, w
        if tried >= max_attempts:
            break
    result.failure = f"no stitch from candidate {current} at waypoint {k} ({tried} attempts)"
    return None


def _smoothed(checker: ExactChecker, spheres: SphereChecker, path: np.ndarray, clock: Clock) -> Smoothed:
    """The free polynomial near ``path`` if it is less jerky than the path (not always: a long path refitted
    at uniform arc length can bend more than the candidates it joins)."""
    t0 = clock.now()
    fit = smooth(checker, spheres, path)
    before, after = jerk(path), jerk(fit.waypoints) if fit else None
    keep = after is not None and after < before
    return Smoothed(
        path=fit.waypoints if keep else None,
        degree=fit.alpha.shape[-1] - 1 if keep else None,
        jerk=(before, after),
        time_s=clock.now() - t0,
    )


def run_to_end(records: Generator, each: Callable[[object], None] | None = None):
    """Consume a record generator, handing each record to ``each``; its return value (the result)."""
    while True:
        try:
            record = next(records)
        except StopIteration as done:
            return done.value
        if each is not None:
            each(record)


def stitch(checker: ExactChecker, candidates: np.ndarray, costs: np.ndarray, **options) -> StitchResult:
    """Run :func:`stitch_steps` to the end and return its result."""
    return run_to_end(stitch_steps(checker, candidates, costs, **options))
