"""The guide costs of :mod:`gpd_viz.costs` and their gradient, compiled: the twin of ``costs._costs``.

The eager implementation builds an autograd graph of a few hundred small tensor ops per call; this kernel
walks each trajectory once instead (:func:`_trajectories`):

1. forward kinematics of all its waypoints and the sphere centres (:mod:`gpd_viz.kernel.fk`);
2. a broad phase (:func:`_anchor_distances`): the exact distance of each group's anchor sphere
   (:class:`gpd_viz.kernel.model.KernelRobot`) to every obstacle at every waypoint (and, for swept guides,
   at every segment's midpoint). Distances are 1-Lipschitz and links rigid, so the anchor's distance less
   a sphere's offset from it bounds the sphere's: a group whose bound clears every obstacle is skipped,
   otherwise only the obstacles its bound does not clear are looked at, sphere by sphere, and exact terms
   are evaluated only where the sphere's own bound lets them be non-zero;
3. the terms (:func:`_waypoint_terms`, :func:`_swept_terms`, :func:`_self_terms`, :func:`_limit_terms`) and
   their gradient with respect to the sphere centres, each distance grown by the pinned ends' allowance
   (the overlap at the start and goal, fading along the path; it is constant in q);
4. the chain rule through forward kinematics without a graph (:func:`gpd_viz.kernel.fk.joint_gradient`),
   at the waypoints with a non-zero gradient.

The values are those of the eager implementation (the same terms; broad phases skip only zeros), computed
in float64; ``tests/test_cost_kernel.py`` compares both on real scenes.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
import torch

from . import fk, sdf
from .model import KernelChecker, KernelRobot

INTERSECTION, SWEPT = 0, 1
LEAD_NEAR = 0.1  # m: a group's anchor distances are computed exactly where its lead's bound is this near
_KIND_CODES = {"intersection": INTERSECTION, "swept": SWEPT}  # by costs.GuideKind value (costs imports this module)


class GuideSettings(NamedTuple):
    """The constants of one call, the same for every guide."""

    with_grad: bool  # also compute d total / d q
    margin: float  # m: the checker's sphere inflation, for the colliding flag
    self_clearance: float  # m: the self term penalises sphere pairs closer than this
    self_stride: int  # the self term looks at every self_stride-th waypoint
    limit_margin: float  # rad: the limit term starts this far inside the joint limits
    broad_slack: float  # m: what broad phases keep extra, for float rounding


class GuideArrays(NamedTuple):
    """Per-guide parameters, each (G,)."""

    kind: np.ndarray  # INTERSECTION or SWEPT
    clearance: np.ndarray
    limit_weight: np.ndarray
    self_weight: np.ndarray


class _Work(NamedTuple):
    """Scratch space of one thread, for paths of H waypoints."""

    frame_r: np.ndarray  # (F, 3, 3, H) world rotations
    frame_p: np.ndarray  # (F, 3, H) world positions
    centers: np.ndarray  # (S, 3, H) sphere centres: anchors and self spheres always, others when near
    anchor_d: np.ndarray  # (A, O, H) each anchor's obstacle distances
    anchor_mid: np.ndarray  # (A, O, H - 1) the same at the segments' midpoints (swept guides)
    mid: np.ndarray  # (3, H - 1)
    nearest: np.ndarray  # (A, H) min over obstacles less the anchor's bound: <= any of its group's spheres'
    g_c: np.ndarray  # (H, S, 3) d cost / d sphere centre
    touched: np.ndarray  # (H,) waypoints with a non-zero sphere gradient
    close: np.ndarray  # (O,) the obstacles near one group at one waypoint
    cos: np.ndarray  # (J, H)
    sin: np.ndarray  # (J, H)
    tmp: np.ndarray  # (3, 3, H)
    force: np.ndarray  # (F, 3) per frame: sum of g_s, then over its subtree
    torque: np.ndarray  # (F, 3) sum of c_s x g_s, likewise


_threads = 1


def set_threads(count: int) -> None:
    """Split each call's trajectories over ``count`` threads (Numba's threading layer); 1 by default.

    Off by default because the layer's worker threads, once started, stay in the process, where they slow
    PyTorch work on the app's main thread on a machine with few cores (docs/design.md). Values are
    bitwise the same for any count.
    """
    global _threads
    if count < 1 or count > numba.config.NUMBA_NUM_THREADS:
        raise ValueError(f"threads must be within 1..{numba.config.NUMBA_NUM_THREADS}, got {count}")
    _threads = int(count)


def guide_arrays(guides) -> GuideArrays:
    """The parameters of :class:`gpd_viz.costs.Guide` s as arrays."""
    return GuideArrays(
        kind=np.array([_KIND_CODES[g.kind] for g in guides], dtype=np.int64),
        clearance=np.array([g.clearance for g in guides], dtype=np.float64),
        limit_weight=np.array([g.limit_weight for g in guides], dtype=np.float64),
        self_weight=np.array([g.self_weight for g in guides], dtype=np.float64),
    )


def run(
    robot: KernelRobot,
    checker: KernelChecker,
    guides,
    q: torch.Tensor,
    pin: torch.Tensor,
    settings: GuideSettings,
) -> tuple[dict[str, torch.Tensor], torch.Tensor, torch.Tensor | None]:
    """Terms (G, N) ``collision``, ``limits``, ``self``, ``total``; colliding (G, N) bool; and, with
    ``settings.with_grad``, d total / d q (G, N, H, J), for trajectories q (G, N, H, J) on the CPU under
    ``guides`` (one per g). ``pin`` (2, H): the share of the start's and the goal's overlap allowed at each
    waypoint (:meth:`gpd_viz.collision.SphereChecker.pin_weights`)."""
    g, n, h, joints = q.shape
    if joints != robot.joints or tuple(pin.shape) != (2, h) or len(guides) != g:
        raise ValueError(
            f"expected q (G, N, H, {robot.joints}) for G = {len(guides)} guides and pin (2, H), "
            f"got {tuple(q.shape)} and {tuple(pin.shape)}"
        )
    spheres = checker.end_overlap.shape[1]
    if spheres != robot.obstacle_spheres:
        raise ValueError(
            f"the checker was built for {spheres} obstacle spheres, the robot has {robot.obstacle_spheres}"
        )
    if checker.pair_i.size and max(checker.pair_i.max(), checker.pair_j.max()) >= robot.sphere_radius.shape[0]:
        raise ValueError(f"the checker's self pairs name spheres beyond the robot's {robot.sphere_radius.shape[0]}")
    qq = np.ascontiguousarray(q.detach().reshape(g * n, h, joints).numpy().astype(np.float64))
    costs = np.zeros((g * n, 3))
    colliding = np.zeros(g * n, dtype=np.bool_)
    grad = np.zeros((g * n, h, joints) if settings.with_grad else (0, h, joints))
    pin_weights = np.ascontiguousarray(pin.detach().cpu().numpy().astype(np.float64))
    args = (
        qq,
        n,
        pin_weights,
        guide_arrays(guides),
        settings,
        robot.arrays(),
        checker.arrays(),
        costs,
        colliding,
        grad,
    )
    threads = min(_threads, g * n)
    if threads == 1:
        _trajectories(0, g * n, *args)
    else:
        numba.set_num_threads(threads)
        _parallel(threads, *args)
    out = torch.from_numpy(costs).to(q.dtype).view(g, n, 3)
    terms = {"collision": out[..., 0], "limits": out[..., 1], "self": out[..., 2]}
    terms["total"] = terms["collision"] + terms["limits"] + terms["self"]
    grad_q = torch.from_numpy(grad).to(q.dtype).view(g, n, h, joints) if settings.with_grad else None
    return terms, torch.from_numpy(colliding).view(g, n), grad_q


# ---------------------------------------------------------------------------------------------- compiled
# The pieces of one trajectory's pass are inlined (inline="always") straight into _trajectories' loop: a call
# passes, and reference-counts, every array of the named tuples, which slows the kernel; and inlining into a
# function that is itself inlined copies the code again, which slows compiling.


@numba.njit(cache=True, parallel=True)
def _parallel(chunks, q, n, pin, guides, settings, robot, checker, costs, colliding, grad):
    """:func:`_trajectories` over all of q in ``chunks`` contiguous runs of trajectories, one per thread
    (compiled on first use: only with :func:`set_threads` above 1)."""
    m_count = q.shape[0]
    for c in numba.prange(chunks):
        first, last = c * m_count // chunks, (c + 1) * m_count // chunks
        _trajectories(first, last, q, n, pin, guides, settings, robot, checker, costs, colliding, grad)


@numba.njit(cache=True)
def _trajectories(first, last, q, n, pin, guides, settings, robot, checker, costs, colliding, grad):
    """Costs (M, 3) (collision, limits, self), colliding (M,) and gradients (M, H, J) of trajectories
    first..last - 1 of q (M, H, J); trajectory m is guide m // n's. The arguments are those of :func:`run`,
    as arrays and named tuples."""
    h_count, o_count = q.shape[1], checker.obstacle_kind.shape[0]
    f_count, s_count, a_count = robot.parent.shape[0], robot.sphere_frame.shape[0], robot.anchors.shape[0]
    work = _Work(
        np.empty((f_count, 3, 3, h_count)),
        np.empty((f_count, 3, h_count)),
        np.zeros((s_count, 3, h_count)),  # finite where never computed: a zero gradient times it stays zero
        np.empty((a_count, o_count, h_count)),
        np.empty((a_count, o_count, h_count - 1)),
        np.empty((3, h_count - 1)),
        np.empty((a_count, h_count)),
        np.zeros((h_count, s_count, 3)),
        np.zeros(h_count, dtype=np.bool_),
        np.empty(o_count, dtype=np.int64),
        np.empty((q.shape[2], h_count)),
        np.empty((q.shape[2], h_count)),
        np.empty((3, 3, h_count)),
        np.empty((f_count, 3)),
        np.empty((f_count, 3)),
    )
    for m in range(first, last):
        path, guide = q[m], m // n
        clearance, swept = guides.clearance[guide], guides.kind[guide] == SWEPT
        fk.forward(path, robot, work.cos, work.sin, work.tmp, work.frame_r, work.frame_p)
        _centers(robot, work)
        _anchor_distances(robot, checker, work, swept, settings.broad_slack)
        _near_centers(robot, checker, work, settings, clearance, swept)
        collision, hit = _waypoint_terms(robot, checker, work, pin, settings, clearance, swept)
        if swept:
            collision += _swept_terms(robot, checker, work, pin, settings, clearance)
        self_cost = _self_terms(robot, checker, work, settings, guides.self_weight[guide])
        with_grad = settings.with_grad
        limits = _limit_terms(path, robot, settings.limit_margin, guides.limit_weight[guide], with_grad, grad, m)
        for h in range(path.shape[0]):
            if work.touched[h]:
                work.touched[h] = False
                fk.joint_gradient(
                    h, robot, work.frame_r, work.frame_p, work.centers, work.g_c, work.force, work.torque, grad[m]
                )
        costs[m, 0], costs[m, 1], costs[m, 2], colliding[m] = collision, limits, self_cost, hit


@numba.njit(cache=True, inline="always")
def _centers(robot, work):
    """The centres every trajectory needs: each group's anchor and the self spheres (self_first..) at every
    waypoint. An obstacle group's other spheres wait for the broad phase (:func:`_near_centers`): many
    groups are far from every obstacle all along a path."""
    for a in range(robot.obstacle_groups):
        if robot.anchors[a] < robot.self_first:  # the rest come with the self spheres
            fk.sphere_centers(robot, work.frame_r, work.frame_p, work.centers, robot.anchors[a], robot.anchors[a] + 1)
    last = robot.sphere_frame.shape[0]
    fk.sphere_centers(robot, work.frame_r, work.frame_p, work.centers, robot.self_first, last)


@numba.njit(cache=True, inline="always")
def _near_centers(robot, checker, work, settings, clearance, swept):
    """The centres of every obstacle group that the terms will look at, at every waypoint: those whose bound
    comes within reach of an obstacle at a waypoint (:func:`_waypoint_terms`) or along a segment
    (:func:`_swept_terms`). Decided once here, so that the terms' loops stay free of the check."""
    if robot.self_first == 0:  # with one set every centre is computed already
        return
    near = settings.margin if swept else max(settings.margin, clearance)
    for a in range(robot.obstacle_groups):
        needed = False
        for h in range(work.centers.shape[2]):
            if work.nearest[a, h] < near:
                needed = True
                break
        if swept and not needed:
            for h in range(work.centers.shape[2] - 1):
                if _swept_close(robot, checker, work, h, a, clearance, settings.broad_slack) > 0:
                    needed = True
                    break
        if needed:
            for e in range(robot.group_start[a], robot.group_start[a + 1]):
                s = robot.group_spheres[e]
                if s != robot.anchors[a]:
                    fk.sphere_centers(robot, work.frame_r, work.frame_p, work.centers, s, s + 1)


@numba.njit(cache=True, inline="always")
def _anchor_distances(robot, checker, work, swept, slack):
    """The broad phase's distances: each anchor's to every obstacle at every waypoint (work.anchor_d), their
    minimum less the anchor's bound (work.nearest) and, for swept guides, each anchor's at the segments'
    midpoints (work.anchor_mid). Twin: :meth:`gpd_viz.collision.SphereChecker.distance_bound`.

    Exact for each frame's lead group; for the others a lower bound, the lead's distance less the anchors'
    offset (distances are 1-Lipschitz), replaced by the exact distance where it comes within ``LEAD_NEAR`` of
    the group. Every later test reads these as lower bounds, so the terms are the same either way."""
    kinds, centers, rotations, sizes = _obstacles(checker)
    h_count, mid = work.centers.shape[2], work.mid
    for a in range(robot.obstacle_groups):  # leads first: every other group reads its lead's
        if robot.group_lead[a] != a:
            continue
        anchor = work.centers[robot.anchors[a]]
        for o in range(kinds.shape[0]):
            sdf.distances(o, kinds, centers, rotations, sizes, anchor[0], anchor[1], anchor[2], work.anchor_d[a, o])
        if swept:
            for i in range(3):
                for h in range(h_count - 1):
                    mid[i, h] = (anchor[i, h] + anchor[i, h + 1]) / 2
            for o in range(kinds.shape[0]):
                sdf.distances(o, kinds, centers, rotations, sizes, mid[0], mid[1], mid[2], work.anchor_mid[a, o])
    for a in range(robot.obstacle_groups):
        lead, offset, reach = robot.group_lead[a], robot.group_offset[a], robot.anchor_bound[a] + slack + LEAD_NEAR
        if lead != a:
            s = robot.anchors[a]
            for o in range(kinds.shape[0]):
                for h in range(h_count):
                    d = work.anchor_d[lead, o, h] - offset
                    if d < reach:
                        x, y, z = work.centers[s, 0, h], work.centers[s, 1, h], work.centers[s, 2, h]
                        d = sdf.signed_distance(o, kinds, centers, rotations, sizes, x, y, z, False)[0]
                    work.anchor_d[a, o, h] = d
                if swept:
                    for h in range(h_count - 1):
                        d = work.anchor_mid[lead, o, h] - offset  # midpoints of rigidly joined points: as far apart
                        if d < reach:
                            x = (work.centers[s, 0, h] + work.centers[s, 0, h + 1]) / 2
                            y = (work.centers[s, 1, h] + work.centers[s, 1, h + 1]) / 2
                            z = (work.centers[s, 2, h] + work.centers[s, 2, h + 1]) / 2
                            d = sdf.signed_distance(o, kinds, centers, rotations, sizes, x, y, z, False)[0]
                        work.anchor_mid[a, o, h] = d
        work.nearest[a, :] = np.inf
        for o in range(kinds.shape[0]):
            for h in range(h_count):
                work.nearest[a, h] = min(work.nearest[a, h], work.anchor_d[a, o, h])
        for h in range(h_count):
            work.nearest[a, h] -= robot.anchor_bound[a] + slack


@numba.njit(cache=True, inline="always")
def _obstacles(checker):
    """The arrays of :func:`gpd_viz.kernel.sdf.signed_distance`: kind, centre, rotation and size."""
    return checker.obstacle_kind, checker.obstacle_center, checker.obstacle_rotation, checker.obstacle_size


@numba.njit(cache=True, inline="always")
def _add(g, h, s, k, x, y, z):
    g[h, s, 0] += k * x
    g[h, s, 1] += k * y
    g[h, s, 2] += k * z


@numba.njit(cache=True, inline="always")
def _allowance(pin, end_overlap, h, s, o):
    """The pinned ends' allowance of sphere s against obstacle o at waypoint h (SphereChecker.path_allowance)."""
    return pin[0, h] * end_overlap[0, s, o] + pin[1, h] * end_overlap[1, s, o]


@numba.njit(cache=True, inline="always")
def _waypoint_terms(robot, checker, work, pin, settings, clearance, swept):
    """Sphere-obstacle terms at the waypoints: the colliding flag (a sphere, grown by the margin, overlapping
    an obstacle beyond the allowance) and, for intersection guides, the intersection term and its gradient.
    Returns (term, flag). Twins: :meth:`gpd_viz.collision.SphereChecker.obstacle_hits` and
    ``costs._penetration`` at the waypoints."""
    kinds, centers, rotations, sizes = _obstacles(checker)
    margin, slack, with_grad = settings.margin, settings.broad_slack, settings.with_grad
    near = margin if swept else max(margin, clearance)  # below this a sphere-obstacle pair counts
    collision, hit, close = 0.0, False, work.close
    for h in range(work.centers.shape[2]):
        for a in range(robot.obstacle_groups):
            if work.nearest[a, h] >= near or (hit and swept):
                continue
            count = 0  # the obstacles near the group
            for o in range(kinds.shape[0]):
                if work.anchor_d[a, o, h] - robot.anchor_bound[a] - slack < near:
                    close[count] = o
                    count += 1
            if count == 0:
                continue
            for e in range(robot.group_start[a], robot.group_start[a + 1]):
                s = robot.group_spheres[e]
                r, reach = robot.sphere_radius[s], robot.sphere_reach[s] + slack
                x, y, z = work.centers[s, 0, h], work.centers[s, 1, h], work.centers[s, 2, h]
                for c in range(count):
                    o = close[c]
                    bound = work.anchor_d[a, o, h] - reach - r  # <= the sphere's signed distance
                    flag = not hit and bound < margin
                    point = not swept and bound < clearance
                    if not (flag or point):
                        continue
                    d = sdf.signed_distance(o, kinds, centers, rotations, sizes, x, y, z, False)[0]
                    d += _allowance(pin, checker.end_overlap, h, s, o)
                    if flag and d - r < margin:
                        hit = True
                    depth = clearance - (d - r)
                    if point and depth > 0.0:
                        collision += depth * depth
                        if with_grad:
                            _, gx, gy, gz = sdf.signed_distance(o, kinds, centers, rotations, sizes, x, y, z, True)
                            _add(work.g_c, h, s, -2.0 * depth, gx, gy, gz)
                            work.touched[h] = True
    return collision, hit


@numba.njit(cache=True, inline="always")
def _swept_close(robot, checker, work, h, a, clearance, slack):
    """How many obstacles the group of anchor a may come within ``clearance`` of between waypoints h and
    h + 1 (their indices go to work.close). No sphere of the group moves more than |d anchor| + |d R|_F reach
    between the waypoints, and a sphere's midpoint is within its reach of the anchor's."""
    centers, ia, f = work.centers, robot.anchors[a], robot.sphere_frame[robot.anchors[a]]
    move = 0.0
    for i in range(3):
        move += (centers[ia, i, h + 1] - centers[ia, i, h]) ** 2
    turn = 0.0
    for i in range(3):
        for k in range(3):
            turn += (work.frame_r[f, i, k, h + 1] - work.frame_r[f, i, k, h]) ** 2
    link_half = (math.sqrt(move) + math.sqrt(turn) * robot.anchor_reach[a]) / 2
    count = 0
    for o in range(checker.obstacle_kind.shape[0]):
        if work.anchor_mid[a, o, h] - robot.anchor_bound[a] - slack - link_half < clearance:
            work.close[count] = o
            count += 1
    return count


@numba.njit(cache=True, inline="always")
def _swept_terms(robot, checker, work, pin, settings, clearance):
    """The swept-volume term and its gradient: per segment and sphere, the ball around the segment's midpoint
    holding the swept sphere. Twin: the swept branch of ``costs._costs``."""
    kinds, obstacle_centers, rotations, sizes = _obstacles(checker)
    slack, centers, g_c = settings.broad_slack, work.centers, work.g_c
    collision = 0.0
    for h in range(centers.shape[2] - 1):
        for a in range(robot.obstacle_groups):
            count = _swept_close(robot, checker, work, h, a, clearance, slack)
            if count == 0:
                continue
            for e in range(robot.group_start[a], robot.group_start[a + 1]):
                s = robot.group_spheres[e]
                r, reach = robot.sphere_radius[s], robot.sphere_reach[s] + slack
                x, y, z = centers[s, 0, h], centers[s, 1, h], centers[s, 2, h]
                ex, ey, ez = centers[s, 0, h + 1] - x, centers[s, 1, h + 1] - y, centers[s, 2, h + 1] - z
                length = math.sqrt(ex * ex + ey * ey + ez * ez)
                half = length / 2
                for c in range(count):
                    o = work.close[c]
                    if work.anchor_mid[a, o, h] - reach - r - half >= clearance:
                        continue
                    mx, my, mz = x + ex / 2, y + ey / 2, z + ez / 2
                    d = sdf.signed_distance(o, kinds, obstacle_centers, rotations, sizes, mx, my, mz, False)[0]
                    end = checker.end_overlap
                    d += max(_allowance(pin, end, h, s, o), _allowance(pin, end, h + 1, s, o))
                    depth = clearance - (d - r - half)
                    if depth <= 0.0:
                        continue
                    collision += depth * depth
                    if settings.with_grad:  # d depth / d c_h = -grad d / 2 - u / 2, d / d c_h+1 = -grad d / 2 + u / 2
                        _, gx, gy, gz = sdf.signed_distance(
                            o, kinds, obstacle_centers, rotations, sizes, mx, my, mz, True
                        )
                        k = 2.0 * depth
                        inv = 0.5 / length if length > 0.0 else 0.0
                        _add(g_c, h, s, k, -gx / 2 - ex * inv, -gy / 2 - ey * inv, -gz / 2 - ez * inv)
                        _add(g_c, h + 1, s, k, -gx / 2 + ex * inv, -gy / 2 + ey * inv, -gz / 2 + ez * inv)
                        work.touched[h] = work.touched[h + 1] = True
    return collision


@numba.njit(cache=True, inline="always")
def _self_terms(robot, checker, work, settings, weight):
    """The self-collision term and its gradient at every self_stride-th waypoint, pairs of anchor groups
    first. Twins: :meth:`gpd_viz.collision.SphereChecker.close_self_pairs` and the self term of
    ``costs._costs``."""
    centers, anchors, bound, radius = work.centers, robot.anchors, robot.anchor_bound, robot.sphere_radius
    self_clearance = settings.self_clearance
    cost = 0.0
    for h in range(0, centers.shape[2], settings.self_stride):
        for k in range(checker.link_pair_a.shape[0]):
            a, b = checker.link_pair_a[k], checker.link_pair_b[k]
            ia, ib = anchors[a], anchors[b]
            dx = centers[ia, 0, h] - centers[ib, 0, h]
            dy = centers[ia, 1, h] - centers[ib, 1, h]
            dz = centers[ia, 2, h] - centers[ib, 2, h]
            if math.sqrt(dx * dx + dy * dy + dz * dz) - bound[a] - bound[b] >= self_clearance + settings.broad_slack:
                continue
            for p in range(checker.link_pair_start[k], checker.link_pair_start[k] + checker.link_pair_count[k]):
                i, j = checker.pair_i[p], checker.pair_j[p]
                dx = centers[i, 0, h] - centers[j, 0, h]
                dy = centers[i, 1, h] - centers[j, 1, h]
                dz = centers[i, 2, h] - centers[j, 2, h]
                dist = math.sqrt(dx * dx + dy * dy + dz * dz)
                depth = self_clearance - (dist - radius[i] - radius[j])
                if depth <= 0.0:
                    continue
                cost += weight * depth * depth
                if settings.with_grad:
                    k2 = -2.0 * weight * depth / max(dist, sdf.FLOOR)
                    _add(work.g_c, h, i, k2, dx, dy, dz)
                    _add(work.g_c, h, j, -k2, dx, dy, dz)
                    work.touched[h] = True
    return cost


@numba.njit(cache=True, inline="always")
def _limit_terms(path, robot, limit_margin, weight, with_grad, grad, m):
    """The joint-limit term of one path (H, J); with ``with_grad`` its gradient is written to grad[m]
    (before the chain rule adds the others'). Twin: the limit term of ``costs._costs``."""
    limits = 0.0
    for h in range(path.shape[0]):
        for j in range(path.shape[1]):
            over = max(path[h, j] - robot.upper[j] + limit_margin, 0.0)
            under = max(robot.lower[j] + limit_margin - path[h, j], 0.0)
            limits += weight * (over + under) ** 2
            if with_grad:
                grad[m, h, j] = 2.0 * weight * (over - under)
    return limits
