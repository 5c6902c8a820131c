"""Inverse kinematics of a :class:`~gpd_viz.robot.Robot`: damped least squares from many seeds at once.

Each target gets its given seeds plus random ones within the joint limits, and every seed
iterates ``dq = J^T (J J^T + lambda I)^-1 e`` (e: the 6-vector of position error and rotation error
as axis * angle, in the world frame), steps clamped to 0.5 rad and the result to the limits. A seed
has converged when both errors are within tolerance. :func:`solve_batch` runs M targets in one
batch; :func:`solutions` keeps one target's converged seeds; :func:`solve` picks one of them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import torch

from .geometry import matrix_to_quaternion_xyzw, quaternion_xyzw_to_matrix

if TYPE_CHECKING:
    from .robot import Robot

MAX_STEP = 0.5  # rad: the largest joint step of one iteration
DAMPING = 1e-2  # lambda


class IKError(RuntimeError):
    """No inverse-kinematics solution within limits (and, if asked, collision-free)."""


@dataclass(frozen=True)
class IKOptions:
    link: str | None = None  # the link that reaches the pose (None: the robot's tool link)
    num_seeds: int = 64  # seeds per target: the given ones, then random ones within limits
    iterations: int = 150
    pos_tol: float = 1e-3  # m
    rot_tol: float = 1e-2  # rad


def solve(
    robot: Robot,
    position,
    quaternion_xyzw,
    *,
    seeds: torch.Tensor | None = None,
    near: torch.Tensor | None = None,
    valid: Callable[[torch.Tensor], torch.Tensor] | None = None,
    generator: torch.Generator | None = None,
    options: IKOptions = IKOptions(),
) -> torch.Tensor:
    """One joint configuration (D,) reaching a pose, within limits.

    Among converged solutions, those for which ``valid(q (K, 7)) -> bool (K,)`` holds (e.g. collision-free)
    are preferred, and the one nearest ``near`` (default: the first seed) is returned.
    Raises :class:`IKError` when no seed converges, or when none of the solutions is valid.
    """
    found = solutions(robot, position, quaternion_xyzw, seeds=seeds, generator=generator, options=options)
    link = options.link or robot.tool_link
    if found.shape[0] == 0:
        raise IKError(
            f"no IK solution for {link} at position {list(map(float, position))} "
            f"within joint limits ({options.num_seeds} seeds)"
        )
    if valid is not None:
        ok = valid(found)
        if not bool(ok.any()):
            raise IKError(
                f"{found.shape[0]} IK solutions for {link} reach the pose, but none is valid (all in collision)"
            )
        found = found[ok]
    reference = near if near is not None else (seeds[0] if seeds is not None and len(seeds) else found[0])
    distance = (found - reference.to(found)).abs().sum(-1)
    return found[distance.argmin()]


def solutions(
    robot: Robot,
    position,
    quaternion_xyzw,
    *,
    seeds: torch.Tensor | None = None,
    generator: torch.Generator | None = None,
    options: IKOptions = IKOptions(),
) -> torch.Tensor:
    """All converged solutions (K, 7) for one pose, from the given and random seeds."""
    opts: dict[str, Any] = dict(dtype=robot.dtype, device=robot.device)
    position = torch.as_tensor(position, **opts)[None]
    quaternion = torch.as_tensor(quaternion_xyzw, **opts)[None]
    given = None if seeds is None else torch.as_tensor(seeds, **opts).reshape(1, -1, robot.dof)
    q, done = solve_batch(robot, position, quaternion, seeds=given, generator=generator, options=options)
    return q[0][done[0]]


def solve_batch(
    robot: Robot,
    positions: torch.Tensor,
    quaternions_xyzw: torch.Tensor,
    *,
    seeds: torch.Tensor | None = None,
    generator: torch.Generator | None = None,
    options: IKOptions = IKOptions(),
) -> tuple[torch.Tensor, torch.Tensor]:
    """IK for M targets at once: positions (M, 3), quaternions (M, 4), optional seeds (M, G, 7).

    Returns q (M, K, 7) and converged (M, K), K = max(num_seeds, G).
    """
    opts: dict[str, Any] = dict(dtype=robot.dtype, device=robot.device)
    m = positions.shape[0]
    d = robot.dof
    given = torch.zeros(m, 0, d, **opts) if seeds is None else seeds.to(**opts)
    count = max(options.num_seeds, given.shape[1])
    # drawn in float32 whatever the IK's dtype, so that a float64 solve starts where a float32 one does
    random = torch.rand(m, count - given.shape[1], d, generator=generator, device=robot.device).to(robot.dtype)
    q = robot.clamp(torch.cat([given, robot.lower + (robot.upper - robot.lower) * random], dim=1)).reshape(-1, d)
    target_p = positions.to(**opts).repeat_interleave(count, dim=0)  # (M K, 3)
    target_r = quaternion_xyzw_to_matrix(quaternions_xyzw.to(**opts)).repeat_interleave(count, dim=0)
    damping = DAMPING * torch.eye(6, **opts)
    for _ in range(options.iterations):
        pose, jac = robot.jacobian(q, options.link)
        error = _pose_error(pose, target_p, target_r)  # (M K, 6)
        step = (jac.transpose(-1, -2) @ torch.linalg.solve(jac @ jac.transpose(-1, -2) + damping, error[..., None]))[
            ..., 0
        ]
        q = robot.clamp(q + step.clamp(-MAX_STEP, MAX_STEP))
    error = _pose_error(robot.link_pose(q, options.link), target_p, target_r)
    done = (error[:, :3].norm(dim=-1) < options.pos_tol) & (error[:, 3:].norm(dim=-1) < options.rot_tol)
    return q.reshape(m, count, d), done.reshape(m, count)


def _pose_error(pose: torch.Tensor, target_p: torch.Tensor, target_r: torch.Tensor) -> torch.Tensor:
    """(K, 4, 4) -> (K, 6): position error and rotation error (axis * angle) in the world frame."""
    dp = target_p - pose[:, :3, 3]
    r = target_r @ pose[:, :3, :3].transpose(-1, -2)
    return torch.cat([dp, _log_so3(r)], dim=-1)


def _log_so3(r: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (..., 3, 3) -> rotation vectors (..., 3), robust near 0 and pi."""
    q = matrix_to_quaternion_xyzw(r)
    q = torch.where(q[..., 3:] < 0, -q, q)  # shortest rotation
    v, w = q[..., :3], q[..., 3]
    norm = v.norm(dim=-1)
    angle = 2 * torch.atan2(norm, w)
    scale = torch.where(norm > 1e-7, angle / norm.clamp_min(1e-12), 2.0 / w.clamp_min(1e-12))
    return v * scale[..., None]
