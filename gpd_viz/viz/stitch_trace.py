"""What the app keeps of a stitching run: the records as events, and their workspace geometry.

:class:`StitchTrace` consumes the records of :func:`gpd_viz.planners.stitch_stream`
one at a time (so the view can redraw while RRT-Connect works) and keeps, in hand
positions: the colliding windows (red), the RRT-Connect stitches (yellow) and, once
the stream returns, the final path (green: the smoothed polynomial when smoothing
found one).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from ..planners import Context
from ..stitching import Segment, Smoothed, StitchAttempt, StitchResult, WindowCheck
from .history import hand_positions


def counted(n: int, noun: str, plural: str | None = None) -> str:
    """``1 segment``, ``2 segments``."""
    return f"{n} {noun if n == 1 else plural or noun + 's'}"


@dataclass(frozen=True)
class StitchEvent:
    text: str
    configuration: np.ndarray  # (D,) where the event happens, for the ghost robot
    hand: np.ndarray  # (3,) the hand there, for the marker


@dataclass
class StitchTrace:
    context: Context
    candidates: np.ndarray  # (M, H, 7)
    hands: np.ndarray = field(init=False)  # (M, H, 3)
    windows: list[np.ndarray] = field(default_factory=list)  # colliding segments, each (2, 3)
    stitches: list[np.ndarray] = field(default_factory=list)  # RRT-Connect paths, each (K, 3)
    events: list[StitchEvent] = field(default_factory=list)
    result: StitchResult | None = None
    final: np.ndarray | None = None  # (K, 7) the stitched path once successful
    final_hands: np.ndarray | None = None  # (K, 3)

    def __post_init__(self) -> None:
        self.hands = hand_positions(self.context, torch.as_tensor(self.candidates))

    def _event(self, text: str, configuration: np.ndarray) -> None:
        hand = hand_positions(self.context, torch.as_tensor(configuration))
        self.events.append(StitchEvent(text, configuration, hand))

    def add(self, record) -> None:
        """Take one record of the stitching stream."""
        if isinstance(record, WindowCheck):
            if record.valid:  # free windows are the rule; only collisions are events worth stepping to
                return
            k, c = record.waypoint, record.candidate
            self.windows.append(self.hands[c, k : k + 2])
            self._event(f"candidate {c}: segment {k}->{k + 1} collides ({record.reason})", self.candidates[c, k])
        elif isinstance(record, StitchAttempt):
            c, w = record.target
            verdict = f"connected in {record.time_s:.2f} s" if record.success else f"failed: {record.failure}"
            self._event(f"RRT-Connect to candidate {c}, waypoint {w}: {verdict}", self.candidates[c, w])
        elif isinstance(record, Segment):
            if record.kind == "stitch":
                self.stitches.append(hand_positions(self.context, torch.as_tensor(record.path)))
                text = f"stitch segment, {len(record.path)} waypoints"
            else:
                text = f"candidate {record.candidate}, waypoints {record.first}..{record.last}"
            self._event(text, record.path[-1])
        elif isinstance(record, Smoothed):
            before, after = record.jerk
            if record.path is not None:
                text = f"smoothed: a free degree-{record.degree} polynomial, jerk {before:.0f} -> {after:.0f} rad/s³"
            elif after is None:
                text = "no free polynomial near the stitched path: kept as stitched"
            else:
                text = f"kept as stitched: the free polynomial is jerkier ({after:.0f} vs {before:.0f} rad/s³)"
            self._event(f"{text}, {record.time_s:.2f} s", self.candidates[0, -1])

    def finish(self, result: StitchResult) -> None:
        self.result = result
        if result.success:
            self.final = result.final
            self.final_hands = hand_positions(self.context, torch.as_tensor(self.final))
            if len(result.segments) == 1 and result.segments[0].kind == "candidate":
                what = f"nothing to stitch: candidate {result.segments[0].candidate} is free, kept as it is"
            else:
                what = counted(len(result.segments), "segment")
            self._event(
                f"success: {what}, {counted(len(self.final), 'waypoint')}, {result.time_s:.2f} s", self.final[-1]
            )
        else:
            where = self.events[-1].configuration if self.events else self.candidates[0, 0]
            self._event(f"failed: {result.failure}", where)
