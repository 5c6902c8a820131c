"""Where a robot's hand can work, from its kinematics, and the scene families carried over to it.

The families (:mod:`.scenegen`, :mod:`.wide_families`) are drawn in the Panda's terms: furniture at
distances and heights that suit its shoulder and reach, hand targets a grasp depth behind the point
between its fingertips. Another arm gets the same scenes under a similarity about the shoulder:

    x' = s' + k (x - s),   k = r' / r,

with s, s' the shoulders (the first joint whose axis crosses the base joint's), r, r' the reaches (the
99th percentile of the shoulder-to-grasp-point distance over uniform random joints within the limits),
and sizes times k. A hand target keeps its orientation; its grasp point maps, and the hand stands that
robot's grasp depth behind it. The Panda's own workspace maps nothing, so its scenes are drawn exactly as
they always were.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np
import torch

from ..robot import ARM_JOINTS, Robot
from ..scene import Box, Cylinder, Obstacle, RobotSetup, Sphere
from .placing import GRASP_DEPTH, Target

REACH_SAMPLES = 8192
REACH_QUANTILE = 0.99  # the full stretch is reached only at a few poses; the 99th percentile is stable


@dataclass(frozen=True)
class Workspace:
    shoulder: tuple[float, float, float]  # world point that reach is measured from
    reach: float  # m from the shoulder to the grasp point, REACH_QUANTILE of random poses
    grasp_depth: float  # m from the tool frame to the grasp point, along the tool's z (its approach axis)


def grasp_depth(robot: Robot) -> float:
    """The Panda's :data:`GRASP_DEPTH` (the point between its fingertips); for another arm, how far its
    tool's collision spheres (the tool link's and those of links fixed below it) reach along the tool's z."""
    if robot.joint_names == ARM_JOINTS:
        return GRASP_DEPTH
    tool = robot.link_index(robot.tool_link)
    below = {tool}
    for link, parent in enumerate(robot.link_parents):  # parents come first
        if parent in below:
            below.add(link)
    zero = torch.zeros(robot.dof, dtype=robot.dtype, device=robot.device)
    pose = robot.link_pose(zero)
    n = robot.obstacle_spheres
    mine = torch.tensor([int(k) in below for k in robot.sphere_link[:n]], device=robot.device)
    if not bool(mine.any()):
        return 0.0
    local = (robot.spheres(zero)[:n][mine] - pose[:3, 3]) @ pose[:3, :3]  # (k, 3) in the tool frame
    return max(0.0, float((local[:, 2] + robot.sphere_radii[:n][mine]).max()))


def workspace_of(robot: Robot) -> Workspace:
    """The :class:`Workspace` of ``robot`` (in float64, as :func:`setup_workspace` builds it), from its joint
    axes, limits and tool spheres (deterministic)."""
    points, axes = robot.joint_axes(torch.zeros(robot.dof, dtype=torch.float64))
    crossing = [k for k in range(1, robot.dof) if abs(float(axes[k] @ axes[0])) < 0.99]
    shoulder = points[crossing[0] if crossing else 0]
    depth = grasp_depth(robot)
    generator = torch.Generator().manual_seed(0)
    u = torch.rand(REACH_SAMPLES, robot.dof, generator=generator, dtype=torch.float64)
    pose = robot.link_pose(robot.lower + (robot.upper - robot.lower) * u)
    grasp = pose[:, :3, 3] + depth * pose[:, :3, 2]
    reach = float((grasp - shoulder).norm(dim=-1).quantile(REACH_QUANTILE))
    return Workspace(tuple(float(v) for v in shoulder), reach, depth)


@lru_cache(maxsize=8)
def setup_workspace(setup: RobotSetup) -> Workspace:
    return workspace_of(Robot.of(setup, dtype=torch.float64))


def panda_workspace() -> Workspace:
    return setup_workspace(RobotSetup())


def carry_over(
    obstacles: list[Obstacle], targets: list[Target], to: Workspace, source: Workspace | None = None
) -> tuple[list[Obstacle], list[Target]]:
    """A scene drawn for ``source`` (default: the Panda's workspace) mapped onto ``to``; unchanged when
    they are the same."""
    source = source or panda_workspace()
    if to == source:
        return obstacles, targets
    k = to.reach / source.reach
    a, b = np.array(source.shoulder), np.array(to.shoulder)

    def point(p) -> tuple[float, float, float]:
        return tuple(float(v) for v in b + k * (np.asarray(p, dtype=np.float64) - a))

    def obstacle(o: Obstacle) -> Obstacle:
        if isinstance(o, Box):
            return replace(o, position=point(o.position), size=tuple(float(k * v) for v in o.size))
        if isinstance(o, Cylinder):
            return replace(o, position=point(o.position), radius=k * o.radius, height=k * o.height)
        if isinstance(o, Sphere):
            return replace(o, position=point(o.position), radius=k * o.radius)
        raise TypeError(f"cannot carry over {type(o).__name__}")

    def target(t: Target) -> Target:
        approach = t.rotation[:, 2]
        grasp = np.array(point(t.position + source.grasp_depth * approach))
        return replace(t, position=grasp - to.grasp_depth * approach)

    return [obstacle(o) for o in obstacles], [target(t) for t in targets]
