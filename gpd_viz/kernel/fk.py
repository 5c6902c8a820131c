"""Forward kinematics of one path and its chain rule, compiled: the twin of :meth:`gpd_viz.robot.Robot.spheres`.

The robot is the named tuple of :meth:`gpd_viz.kernel.model.KernelRobot.arrays`. Waypoints are the innermost
axis of every array here, so the loops over them are vectorised.
"""

from __future__ import annotations

import math

import numba


@numba.njit(cache=True)
def forward(q, robot, cos, sin, tmp, frame_r, frame_p):
    """World rotations frame_r (F, 3, 3, H) and positions frame_p (F, 3, H) of every frame along a path
    q (H, J). Twin: ``Robot._forward``, world = parent @ rotation @ Rz(q) @ basis_t. cos, sin (J, H) and
    tmp (3, 3, H) are scratch space."""
    parent, joint, rotation, position, basis_t = (
        robot.parent,
        robot.joint,
        robot.rotation,
        robot.origin_position,
        robot.basis_t,
    )
    h_count = q.shape[0]
    for j in range(q.shape[1]):
        for h in range(h_count):
            cos[j, h] = math.cos(q[h, j])
            sin[j, h] = math.sin(q[h, j])
    for f in range(parent.shape[0]):
        pf = parent[f]
        if pf < 0:
            for i in range(3):
                frame_p[f, i, :] = position[f, i]
                for k in range(3):
                    frame_r[f, i, k, :] = rotation[f, i, k]
            continue
        for i in range(3):
            for h in range(h_count):
                frame_p[f, i, h] = frame_p[pf, i, h] + (
                    frame_r[pf, i, 0, h] * position[f, 0]
                    + frame_r[pf, i, 1, h] * position[f, 1]
                    + frame_r[pf, i, 2, h] * position[f, 2]
                )
            for k in range(3):
                for h in range(h_count):
                    tmp[i, k, h] = (
                        frame_r[pf, i, 0, h] * rotation[f, 0, k]
                        + frame_r[pf, i, 1, h] * rotation[f, 1, k]
                        + frame_r[pf, i, 2, h] * rotation[f, 2, k]
                    )
        j = joint[f]
        if j < 0:
            frame_r[f] = tmp
            continue
        for i in range(3):
            for h in range(h_count):
                a, b = tmp[i, 0, h], tmp[i, 1, h]
                tmp[i, 0, h] = cos[j, h] * a + sin[j, h] * b
                tmp[i, 1, h] = cos[j, h] * b - sin[j, h] * a
        for i in range(3):
            for k in range(3):
                for h in range(h_count):
                    frame_r[f, i, k, h] = (
                        tmp[i, 0, h] * basis_t[f, 0, k]
                        + tmp[i, 1, h] * basis_t[f, 1, k]
                        + tmp[i, 2, h] * basis_t[f, 2, k]
                    )


@numba.njit(cache=True, inline="always")
def sphere_centers(robot, frame_r, frame_p, centers, first, last):
    """World centres (S, 3, H) of collision spheres first..last - 1 at every waypoint, from the frames of
    :func:`forward`. Twin: :meth:`gpd_viz.robot.Robot.spheres`."""
    local = robot.sphere_center
    for s in range(first, last):
        f = robot.sphere_frame[s]
        for i in range(3):
            for h in range(centers.shape[2]):
                centers[s, i, h] = frame_p[f, i, h] + (
                    frame_r[f, i, 0, h] * local[s, 0]
                    + frame_r[f, i, 1, h] * local[s, 1]
                    + frame_r[f, i, 2, h] * local[s, 2]
                )


@numba.njit(cache=True, inline="always")
def joint_gradient(h, robot, frame_r, frame_p, centers, g_c, force, torque, grad):
    """Add to grad (H, J), at waypoint h, the cost's gradient with respect to the joints from its gradient
    g_c (H, S, 3) with respect to the sphere centres, and reset g_c[h] to zeros. Twin: autograd through
    :meth:`gpd_viz.robot.Robot.spheres`.

    For revolute joint j with world axis z_j through p_j, ``d c_s / d q_j = z_j x (c_s - p_j)`` for every
    sphere below joint j, so dJ/dq_j = z_j . (sum c_s x g_s - p_j x sum g_s) over the joint's subtree: two
    3-vector sums per frame, force and torque (F, 3), accumulated up the tree.
    """
    parent, joint, axis, sphere_frame = robot.parent, robot.joint, robot.axis, robot.sphere_frame
    force[:] = 0.0
    torque[:] = 0.0
    for s in range(sphere_frame.shape[0]):
        f = sphere_frame[s]
        gx, gy, gz = g_c[h, s, 0], g_c[h, s, 1], g_c[h, s, 2]
        cx, cy, cz = centers[s, 0, h], centers[s, 1, h], centers[s, 2, h]
        force[f, 0] += gx
        force[f, 1] += gy
        force[f, 2] += gz
        torque[f, 0] += cy * gz - cz * gy
        torque[f, 1] += cz * gx - cx * gz
        torque[f, 2] += cx * gy - cy * gx
        g_c[h, s, 0] = g_c[h, s, 1] = g_c[h, s, 2] = 0.0  # ready for the next trajectory
    for f in range(parent.shape[0] - 1, 0, -1):  # children come after their parents
        for i in range(3):
            force[parent[f], i] += force[f, i]
            torque[parent[f], i] += torque[f, i]
    for f in range(parent.shape[0]):
        j = joint[f]
        if j < 0:
            continue
        # z = R_f axis, p = the joint's origin
        ax, ay, az = axis[f, 0], axis[f, 1], axis[f, 2]
        zx = frame_r[f, 0, 0, h] * ax + frame_r[f, 0, 1, h] * ay + frame_r[f, 0, 2, h] * az
        zy = frame_r[f, 1, 0, h] * ax + frame_r[f, 1, 1, h] * ay + frame_r[f, 1, 2, h] * az
        zz = frame_r[f, 2, 0, h] * ax + frame_r[f, 2, 1, h] * ay + frame_r[f, 2, 2, h] * az
        px, py, pz = frame_p[f, 0, h], frame_p[f, 1, h], frame_p[f, 2, h]
        fx, fy, fz = force[f, 0], force[f, 1], force[f, 2]
        grad[h, j] += (
            zx * (torque[f, 0] - (py * fz - pz * fy))
            + zy * (torque[f, 1] - (pz * fx - px * fz))
            + zz * (torque[f, 2] - (px * fy - py * fx))
        )
