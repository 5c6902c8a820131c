"""What the app keeps of a run: one :class:`StepFrame` of drawing data per diffusion step.

The planner's :class:`~gpd_viz.diffusion.sampler.Step` holds joint-space tensors; the
views need workspace points. :func:`frame_from_step` turns one into the other with one
batched forward-kinematics call, once per step, when the step is first drawn. Scrubbing back
to it then only sends arrays that already exist, and the Rerun recorder logs the same frames.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np
import torch

from ..costs import Guide
from ..diffusion.sampler import Step, decode
from ..planners import Context

ARROWS = 10  # gradient arrows per sample: ten keep 7 guides x 32 samples readable


def arrow_waypoints(horizon: int) -> np.ndarray:
    """The waypoints of a decoded trajectory (H of them) where gradient arrows start: evenly spread, a
    twelfth of the way in from either end, which is fixed (no update there); 4..45 for H = 50."""
    edge = (horizon - 1) // 12
    return np.linspace(edge, horizon - 1 - edge, min(ARROWS, horizon)).round().astype(int)


@dataclass(frozen=True)
class StepFrame:
    """Workspace drawing data of one diffusion step, G guides x N samples."""

    t: int
    control: np.ndarray  # (G, N, L, 3) hand positions of the control configurations
    paths: np.ndarray  # (G, N, H, 3) hand positions along the decoded trajectories
    arrow_from: np.ndarray  # (G, N, A, 3) hand at the trajectory's arrow_waypoints
    arrow_to: np.ndarray  # (G, N, A, 3) the same once the guide's update is applied
    cost: np.ndarray  # (G, N) each guide's cost of its own samples
    colliding: np.ndarray  # (G, N) bool, sphere model
    best: tuple[int, int]  # (guide, sample): the lowest cost among the free samples (or all if none is free)
    best_q: np.ndarray  # (H, 7) that trajectory in joint space

    @property
    def cost_min(self) -> np.ndarray:
        return self.cost.min(axis=1)

    @property
    def cost_mean(self) -> np.ndarray:
        return self.cost.mean(axis=1)


def hand_positions(context: Context, q: torch.Tensor) -> np.ndarray:
    """(..., D) joint batches -> (..., 3) positions of the tool link (the Panda's hand), in one FK call."""
    with torch.no_grad():
        pose = context.robot.link_pose(q.to(context.robot.dtype))
    # A copy: a frame keeps its arrays for the whole run, and a view would keep the 4 x 4 poses with them.
    return pose[..., :3, 3].cpu().numpy().copy()


def frame_from_step(context: Context, step: Step) -> StepFrame:
    g, n, _, length = step.x.shape
    arrows = arrow_waypoints(step.q.shape[2])
    moved = decode(step.x + step.update, step.space)[:, :, arrows]  # (G, N, A, 7)
    # One FK call for control configurations, trajectories and moved waypoints.
    joints = torch.cat([step.x.transpose(-1, -2), step.q, moved], dim=2)
    hands = hand_positions(context, joints)
    control, paths, arrow_to = np.split(hands, [length, length + step.q.shape[2]], axis=2)
    cost, colliding = step.cost.cpu().numpy(), step.colliding.cpu().numpy()
    flat = int(ranking(cost, colliding).argmin())
    best = (flat // n, flat % n)
    return StepFrame(
        step.t,
        control,
        paths,
        paths[:, :, arrows],
        arrow_to,
        cost,
        colliding,
        best,
        step.q[best].double().cpu().numpy(),
    )


def ranking(cost: np.ndarray, colliding: np.ndarray) -> np.ndarray:
    """(G, N) costs and sphere verdicts -> (G * N,) ranks, lowest best: free samples first, then by cost.

    The step's own figures rank the samples: a selection_cost pass per step would cost the live run
    another FK and distance evaluation.
    """
    cost = cost.ravel().astype(np.float64)
    return colliding.ravel() * (1 + cost.max()) + cost


class RunHistory:
    """The steps of one run as they arrive, and their drawing frames, each made when first asked for.

    A frame costs a forward-kinematics pass over every sample's control points and waypoints, about as
    much as the step itself: made per step, it doubled a run. Most steps are never drawn (a live run draws
    the newest step a few times a second); scrubbing and saving make the others, once each.
    The planner thread appends while GUI callbacks read, so access goes through a lock.
    """

    def __init__(
        self,
        planner: str,
        guides: tuple[Guide, ...],
        samples: int,
        seed: int,
        context: Context | None,
        number: int = 0,
    ):
        """``number``: the run's place among the app's runs, which its messages give."""
        self.planner, self.guides, self.samples, self.seed, self.number = planner, guides, samples, seed, number
        self._context = context  # its robot makes the frames
        self._lock = threading.Lock()
        self._steps: list[Step] = []
        self._frames: dict[int, StepFrame] = {}  # by index into the steps

    def append(self, step: Step) -> None:
        with self._lock:
            self._steps.append(step)

    def __len__(self) -> int:
        with self._lock:
            return len(self._steps)

    @property
    def frames(self) -> list[StepFrame]:
        """Every step's frame (those not made yet are made now)."""
        return [self._frame(i) for i in range(len(self))]

    @property
    def steps(self) -> list[Step]:
        with self._lock:
            return list(self._steps)

    def frame_at(self, t: int) -> StepFrame | None:
        """The frame of diffusion step t, or of the newest step if t has not arrived yet."""
        with self._lock:
            index = self._index(t) if self._steps else None
        return None if index is None else self._frame(index)

    def sample_path(self, t: int, guide: int, sample: int) -> np.ndarray | None:
        """(H, 7) joints of one sample at diffusion step t (or at the newest step, as :meth:`frame_at`)."""
        with self._lock:
            return self._steps[self._index(t)].q[guide, sample].double().cpu().numpy() if self._steps else None

    def _frame(self, index: int) -> StepFrame:
        with self._lock:
            frame, step = self._frames.get(index), self._steps[index]
        if frame is None:  # made outside the lock: the planner thread's append need not wait for it
            frame = frame_from_step(self._context, step)
            with self._lock:
                frame = self._frames.setdefault(index, frame)
        return frame

    def _index(self, t: int) -> int:
        # Steps arrive T, T-1, ..., 0: index by distance from the first.
        index = self._steps[0].t - t
        return index if 0 <= index < len(self._steps) else len(self._steps) - 1

    @property
    def finished(self) -> bool:
        with self._lock:
            return bool(self._steps) and self._steps[-1].t == 0

    def _costs(self) -> tuple[np.ndarray, list[np.ndarray]]:
        """Steps (K,) and each step's (G, N) costs."""
        steps = self.steps
        return np.array([s.t for s in steps], dtype=float), [s.cost.cpu().numpy() for s in steps]

    def cost_series(self) -> tuple[np.ndarray, np.ndarray]:
        """Steps (K,) and each guide's minimum cost per step (G, K), for the live plot."""
        t, costs = self._costs()
        return t, np.stack([c.min(axis=1) for c in costs], axis=1) if costs else np.zeros((len(self.guides), 0))

    def sample_series(self, guide: int, sample: int) -> tuple[np.ndarray, np.ndarray]:
        """Steps (K,) and one sample's cost under its guide per step (K,), for the focus plot."""
        t, costs = self._costs()
        return t, np.array([c[guide, sample] for c in costs])
