"""Tests for gpd_viz.geometry: analytic values, trimesh reference, gradients, quaternions."""

import math

import numpy as np
import pytest
import torch
import trimesh
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from gpd_viz.geometry import (
    Shapes,
    matrix_to_quaternion_xyzw,
    quaternion_xyzw_to_matrix,
    signed_distance,
    sphere_signed_distance,
)

S45 = math.sin(math.pi / 4)
IDENTITY_XYZW = (0.0, 0.0, 0.0, 1.0)


def yaw_xyzw(angle: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2))


def distances(shapes: Shapes, points) -> np.ndarray:
    points = torch.as_tensor(points, dtype=shapes.box_center.dtype)
    return signed_distance(shapes, points).numpy()


# --- analytic cases -------------------------------------------------------------------


def test_axis_aligned_box():
    shapes = Shapes.build(boxes=[((1.0, 2.0, 3.0), IDENTITY_XYZW, (2.0, 4.0, 6.0))])
    c = np.array([1.0, 2.0, 3.0])
    cases = [
        (c + [1.5, 0, 0], 0.5),  # outside, face region
        (c + [2.0, 3.0, 0], math.sqrt(2)),  # outside, edge region
        (c + [2.0, 3.0, 4.0], math.sqrt(3)),  # outside, corner region
        (c + [1.0, 0.5, -1.0], 0.0),  # on a face
        (c + [1.0, 2.0, 3.0], 0.0),  # on a corner
        (c + [0.2, 0, 0], -0.8),  # inside, nearest face is +x
        (c + [0, -1.7, 0.5], -0.3),  # inside, nearest face is -y
        (c, -1.0),  # centre
    ]
    points = np.array([p for p, _ in cases])
    expected = np.array([[d] for _, d in cases])
    np.testing.assert_allclose(distances(shapes, points), expected, atol=1e-6)


def test_rotated_box():
    shapes = Shapes.build(
        boxes=[
            ((0, 0, 0), yaw_xyzw(math.pi / 2), (2.0, 1.0, 0.5)),  # local x along world y
            ((0, 0, 0), yaw_xyzw(math.pi / 4), (2.0, 2.0, 2.0)),  # cube, corner along world x
        ]
    )
    r2 = math.sqrt(2)
    # Cube columns: a world point on the x or y axis at t is (t / r2, -+t / r2, 0) locally,
    # so a corner of the rotated cube points along each world axis, at distance r2.
    cases = [
        ((0.8, 0, 0), [0.3, -(1 - 0.8 / r2)]),
        ((0, 1.5, 0), [0.5, 1.5 - r2]),
        ((0, 0.9, 0), [-0.1, -(1 - 0.9 / r2)]),
        ((2.0, 0, 0), [1.5, 2 - r2]),
        ((0, 0, 1.25), [1.0, 0.25]),
    ]
    points = np.array([p for p, _ in cases])
    expected = np.array([d for _, d in cases])
    np.testing.assert_allclose(distances(shapes, points), expected, atol=1e-6)


def test_cylinder():
    # Axis along world x: rotating local z by +90 deg about y gives world x.
    shapes = Shapes.build(cylinders=[((0.5, 0, 0), (0.0, S45, 0.0, S45), 0.2, 0.6)])
    cases = [
        ((0.5, 0.5, 0), 0.3),  # side
        ((1.0, 0, 0), 0.2),  # beyond the cap, on the axis
        ((1.0, 0.1, -0.1), 0.2),  # beyond the cap, off axis
        ((1.1, 0.6, 0), 0.5),  # rim region: q = (0.4, 0.3)
        ((0.8, 0, 0.2), 0.0),  # on the rim
        ((0.5, 0, 0.2), 0.0),  # on the side
        ((0.5, 0, 0), -0.2),  # centre, on the axis
        ((0.75, 0.05, 0), -0.05),  # inside, nearest the cap
        ((0.5, 0.15, 0), -0.05),  # inside, nearest the side
    ]
    points = np.array([p for p, _ in cases])
    expected = np.array([[d] for _, d in cases])
    np.testing.assert_allclose(distances(shapes, points), expected, atol=1e-6)


def test_sphere_and_order():
    shapes = Shapes.build(
        boxes=[((5, 5, 5), IDENTITY_XYZW, (1, 1, 1))],
        cylinders=[((-5, -5, -5), IDENTITY_XYZW, 0.5, 1.0)],
        spheres=[((0, 0, 1), 0.5), ((0, 0, 0), 2.0)],
    )
    points = np.array([(0, 0, 1), (0, 0, 2), (0.3, 0, 1), (0.5, 0, 1)])
    d = distances(shapes, points)
    assert d.shape == (4, 4)
    np.testing.assert_allclose(d[:, 2], [-0.5, 0.5, -0.2, 0.0], atol=1e-6)
    np.testing.assert_allclose(d[:, 3], np.linalg.norm(points, axis=1) - 2.0, atol=1e-6)
    # Boxes first, then cylinders: the far box and cylinder are where they should be.
    np.testing.assert_allclose(d[0, 0], np.linalg.norm([4.5, 4.5, 3.5]), atol=1e-5)
    np.testing.assert_allclose(d[0, 1], np.linalg.norm([math.hypot(5, 5) - 0.5, 5.5]), atol=1e-5)


def test_sphere_signed_distance_subtracts_radii():
    shapes = Shapes.build(boxes=[((0, 0, 0), IDENTITY_XYZW, (2, 2, 2))], spheres=[((3, 0, 0), 0.5)])
    centers = torch.tensor([[[2.0, 0, 0], [0, 0, 1.5]]])  # (1, 2, 3)
    radii = torch.tensor([0.25, 0.75])
    d = sphere_signed_distance(shapes, centers, radii)
    np.testing.assert_allclose(d.numpy(), [[[0.75, 0.25], [-0.25, math.hypot(3, 1.5) - 1.25]]], atol=1e-6)
    d = sphere_signed_distance(shapes, centers, 0.25)  # one radius for all
    np.testing.assert_allclose(d.numpy()[0, 0], [0.75, 0.25], atol=1e-6)


# --- against trimesh ------------------------------------------------------------------


def random_pose(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    return rng.uniform(-1, 1, 3), Rotation.random(random_state=rng).as_quat()  # scipy: xyzw


def points_around(rng: np.random.Generator, center: np.ndarray, extent: float, n: int) -> np.ndarray:
    return center + rng.uniform(-extent, extent, (n, 3))


def mesh_signed_distance(mesh: trimesh.Trimesh, center, rotation, points) -> np.ndarray:
    transform = np.eye(4)
    transform[:3, :3] = rotation
    transform[:3, 3] = center
    mesh.apply_transform(transform)
    return -trimesh.proximity.signed_distance(mesh, points)  # trimesh: positive inside


@pytest.mark.parametrize("convention", ["quaternion", "matrix"])
def test_box_matches_trimesh(convention):
    rng = np.random.default_rng(0)
    for _ in range(4):
        center, quat = random_pose(rng)
        size = rng.uniform(0.05, 0.6, 3)
        rotation = Rotation.from_quat(quat).as_matrix()
        if convention == "quaternion":
            shapes = Shapes.build(boxes=[(center, quat, size)])
        else:
            rotation = trimesh.transformations.random_rotation_matrix(rng.uniform(size=3))[:3, :3]
            shapes = Shapes.build(boxes=[(center, IDENTITY_XYZW, size)])
            matrix = torch.tensor(rotation[None], dtype=torch.float32)
            shapes = Shapes(**{**vars(shapes), "box_rotation": matrix})
        points = points_around(rng, center, 0.6, 150)
        expected = mesh_signed_distance(trimesh.creation.box(extents=size), center, rotation, points)
        np.testing.assert_allclose(distances(shapes, points)[:, 0], expected, atol=2e-5)


@pytest.mark.parametrize("convention", ["quaternion", "matrix"])
def test_cylinder_matches_trimesh(convention):
    rng = np.random.default_rng(1)
    sections = 256
    for _ in range(4):
        center, quat = random_pose(rng)
        radius, height = rng.uniform(0.05, 0.3), rng.uniform(0.1, 0.8)
        rotation = Rotation.from_quat(quat).as_matrix()
        if convention == "quaternion":
            shapes = Shapes.build(cylinders=[(center, quat, radius, height)])
        else:
            rotation = trimesh.transformations.random_rotation_matrix(rng.uniform(size=3))[:3, :3]
            shapes = Shapes.build(cylinders=[(center, IDENTITY_XYZW, radius, height)])
            matrix = torch.tensor(rotation[None], dtype=torch.float32)
            shapes = Shapes(**{**vars(shapes), "cyl_rotation": matrix})
        points = points_around(rng, center, 0.6, 150)
        mesh = trimesh.creation.cylinder(radius=radius, height=height, sections=sections)
        expected = mesh_signed_distance(mesh, center, rotation, points)
        # The polygon's edges sit up to r (1 - cos(pi / sections)) inside the true circle.
        tolerance = radius * (1 - math.cos(math.pi / sections)) + 2e-5
        np.testing.assert_allclose(distances(shapes, points)[:, 0], expected, atol=tolerance)


def test_sphere_matches_trimesh():
    rng = np.random.default_rng(2)
    center, radius = rng.uniform(-1, 1, 3), 0.3
    shapes = Shapes.build(spheres=[(center, radius)])
    points = points_around(rng, center, 0.5, 100)
    mesh = trimesh.creation.icosphere(subdivisions=5, radius=radius)
    expected = mesh_signed_distance(mesh, center, np.eye(3), points)
    # Faces of a 5-times subdivided icosphere sit up to ~3e-4 r inside the sphere.
    np.testing.assert_allclose(distances(shapes, points)[:, 0], expected, atol=5e-4 * radius + 1e-5)


# --- gradients ------------------------------------------------------------------------

MIXED = dict(
    boxes=[((0.1, -0.2, 0.3), (0.1, 0.3, -0.2, 0.9), (0.4, 0.3, 0.6))],
    cylinders=[((-0.3, 0.2, 0.0), (0.4, -0.1, 0.3, 0.8), 0.15, 0.5)],
    spheres=[((0.2, 0.3, -0.3), 0.2)],
)


def smooth_mask(shapes: Shapes, points: np.ndarray, margin: float) -> np.ndarray:
    """Points at least ``margin`` from every obstacle's surface and interior kinks.

    Outside a convex shape its distance is C^1. Inside a box or cylinder it is
    ``max_i q_i`` (q = |p| - h, or (|p_xy| - r, |p_z| - h)): kinked where two q_i
    tie and where the coordinate behind the largest q_i is 0.
    """
    s = {name: value.double().numpy() for name, value in vars(shapes).items()}
    ok = np.ones(len(points), dtype=bool)

    def check_box_like(q: np.ndarray, coordinate: np.ndarray) -> np.ndarray:
        d = np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(-1), 0)
        top = np.sort(q, axis=-1)
        kink_free = (top[..., -1] - top[..., -2] > margin) & (
            np.take_along_axis(coordinate, q.argmax(-1)[..., None], -1)[..., 0] > margin
        )
        return (np.abs(d) > margin) & ((d > 0) | kink_free)

    local = np.einsum("pki,kij->pkj", points[:, None] - s["box_center"], s["box_rotation"])
    ok &= check_box_like(np.abs(local) - s["box_half_size"], np.abs(local)).all(-1)
    local = np.einsum("pki,kij->pkj", points[:, None] - s["cyl_center"], s["cyl_rotation"])
    coordinate = np.stack((np.linalg.norm(local[..., :2], axis=-1), np.abs(local[..., 2])), -1)
    q = coordinate - np.stack((s["cyl_radius"], s["cyl_half_height"]), -1)
    ok &= check_box_like(q, coordinate).all(-1)
    r = np.linalg.norm(points[:, None] - s["sphere_center"], axis=-1)
    ok &= ((np.abs(r - s["sphere_radius"]) > margin) & (r > margin)).all(-1)
    return ok


def test_gradcheck_against_finite_differences():
    shapes = Shapes.build(**MIXED, dtype=torch.float64)
    rng = np.random.default_rng(3)
    points = rng.uniform(-0.7, 0.7, (3000, 3))
    points = points[smooth_mask(shapes, points, margin=1e-3)]
    inside = (distances(shapes, points) < 0).any(-1)
    points = np.concatenate((points[~inside][:40], points[inside][:20]))  # both branches
    assert len(points) == 60
    x = torch.tensor(points, requires_grad=True)
    assert torch.autograd.gradcheck(lambda p: signed_distance(shapes, p), (x,), eps=1e-6, atol=1e-6)
    radii = torch.rand(len(points), dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda p, r: sphere_signed_distance(shapes, p, r), (x, radii), eps=1e-6, atol=1e-6)


def point_gradients(shapes: Shapes, points: torch.Tensor) -> torch.Tensor:
    """``(N, O, 3)``: gradient of each obstacle's distance at each point."""
    x = points.clone().requires_grad_(True)
    d = signed_distance(shapes, x)
    columns = [torch.autograd.grad(d[:, o].sum(), x, retain_graph=True)[0] for o in range(shapes.count)]
    return torch.stack(columns, dim=1)


def test_gradient_is_unit_norm_away_from_kinks():
    shapes = Shapes.build(**MIXED)
    rng = np.random.default_rng(4)
    points = rng.uniform(-1.0, 1.0, (2000, 3))
    points = points[smooth_mask(shapes, points, margin=1e-4)]
    grad = point_gradients(shapes, torch.tensor(points, dtype=torch.float32))
    np.testing.assert_allclose(torch.linalg.vector_norm(grad, dim=-1).numpy(), 1.0, atol=1e-5)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_gradients_finite_at_degenerate_points(dtype):
    shapes = Shapes.build(
        boxes=[((0, 0, 0), IDENTITY_XYZW, (2, 2, 2))],
        cylinders=[((0, 0, 0), IDENTITY_XYZW, 0.5, 2.0)],
        spheres=[((0, 0, 0), 0.5)],
        dtype=dtype,
    )
    points = torch.tensor(
        [
            (0, 0, 0),  # box, cylinder and sphere centre
            (1, 0, 0),  # box face
            (1, 1, 0),  # box edge
            (1, 1, 1),  # box corner
            (0, 0, 0.5),  # on the cylinder axis, inside; sphere surface
            (0, 0, 1),  # cylinder cap centre
            (0, 0, 2),  # on the cylinder axis, outside
            (0.5, 0, 1),  # cylinder rim
            (0.5, 0, 0),  # cylinder side
        ],
        dtype=dtype,
    )
    grad = point_gradients(shapes, points)
    assert torch.isfinite(grad).all()
    # Exactly on a face or cap the gradient is the outward normal, not a split subgradient.
    torch.testing.assert_close(grad[1, 0], torch.tensor([1.0, 0, 0], dtype=dtype))
    torch.testing.assert_close(grad[5, 1], torch.tensor([0, 0, 1.0], dtype=dtype))
    torch.testing.assert_close(grad[6, 1], torch.tensor([0, 0, 1.0], dtype=dtype))
    torch.testing.assert_close(grad[8, 1], torch.tensor([1.0, 0, 0], dtype=dtype))
    # Where faces tie (edges, corners, medial planes) the box gradient is still one unit normal.
    box_norm = torch.linalg.vector_norm(grad[:, 0], dim=-1)
    torch.testing.assert_close(box_norm, torch.ones(len(points), dtype=dtype))


def reference_signed_distance(shapes: Shapes, points: torch.Tensor) -> torch.Tensor:
    """``(N, O)``: the closed forms written plainly, differentiated by ordinary autograd."""

    def box_like(q: torch.Tensor) -> torch.Tensor:
        return q.clamp_min(0).norm(dim=-1) + q.amax(dim=-1).clamp_max(0)

    box = torch.einsum("nki,kij->nkj", points[:, None] - shapes.box_center, shapes.box_rotation)
    cyl = torch.einsum("nki,kij->nkj", points[:, None] - shapes.cyl_center, shapes.cyl_rotation)
    cyl_q = torch.stack(
        (cyl[..., :2].norm(dim=-1) - shapes.cyl_radius, cyl[..., 2].abs() - shapes.cyl_half_height), dim=-1
    )
    sphere = (points[:, None] - shapes.sphere_center).norm(dim=-1) - shapes.sphere_radius
    return torch.cat((box_like(box.abs() - shapes.box_half_size), box_like(cyl_q), sphere), dim=-1)


MANY = dict(
    boxes=[
        ((0.1, -0.2, 0.3), (0.1, 0.3, -0.2, 0.9), (0.4, 0.3, 0.6)),
        ((-0.4, 0.4, -0.2), (0.5, 0.5, 0.5, 0.5), (0.2, 0.5, 0.3)),
    ],
    cylinders=[
        ((-0.3, 0.2, 0.0), (0.4, -0.1, 0.3, 0.8), 0.15, 0.5),
        ((0.4, 0.4, 0.4), IDENTITY_XYZW, 0.25, 0.3),
    ],
    spheres=[((0.2, 0.3, -0.3), 0.2), ((-0.5, -0.5, 0.5), 0.3)],
)


@pytest.mark.parametrize("dtype, tolerance", [(torch.float64, 1e-12), (torch.float32, 2e-5)])
def test_custom_backward_matches_autograd_reference(dtype, tolerance):
    shapes = Shapes.build(**MANY, dtype=dtype)
    rng = np.random.default_rng(5)
    points = rng.uniform(-1.0, 1.0, (4000, 3))
    points = points[smooth_mask(shapes, points, margin=1e-4)]
    assert (distances(shapes.to(dtype=torch.float64), points) < 0).any(0).all()  # every obstacle's inside
    weights = torch.tensor(rng.normal(size=(len(points), shapes.count)), dtype=dtype)
    gradients = []
    for function in (signed_distance, reference_signed_distance):
        x = torch.tensor(points, dtype=dtype, requires_grad=True)
        d = function(shapes, x)
        (d * weights).sum().backward()
        gradients.append((d.detach(), x.grad))
    (d, grad), (d_ref, grad_ref) = gradients
    torch.testing.assert_close(d, d_ref, atol=tolerance, rtol=0)
    torch.testing.assert_close(grad, grad_ref, atol=tolerance, rtol=0)
    with torch.no_grad():  # the path without gradients computes the same distances
        plain = signed_distance(shapes, torch.tensor(points, dtype=dtype))
    torch.testing.assert_close(plain, d, atol=0, rtol=0)


@pytest.mark.parametrize("leading", [(), (7,), (2, 3, 4)])
def test_point_gradients_for_any_leading_dims(leading):
    shapes = Shapes.build(**MANY, dtype=torch.float64)
    points = torch.randn(*leading, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(6))
    radii = torch.rand(leading[-1:], dtype=torch.float64)  # one radius per last leading index
    weights = torch.randn(*leading, shapes.count, dtype=torch.float64)
    x, r = points.clone().requires_grad_(True), radii.clone().requires_grad_(True)
    (sphere_signed_distance(shapes, x, r) * weights).sum().backward()
    assert x.grad.shape == points.shape and r.grad.shape == radii.shape
    flat, r_ref = points.reshape(-1, 3).requires_grad_(True), radii.clone().requires_grad_(True)
    d_ref = reference_signed_distance(shapes, flat).reshape(*leading, shapes.count) - r_ref.unsqueeze(-1)
    (d_ref * weights).sum().backward()
    torch.testing.assert_close(x.grad, flat.grad.reshape(points.shape))
    torch.testing.assert_close(r.grad, r_ref.grad)


def test_non_contiguous_points():
    shapes = Shapes.build(**MANY, dtype=torch.float64)
    storage = torch.randn(4, 3, 5, dtype=torch.float64)
    points = storage.transpose(1, 2).requires_grad_(True)  # (4, 5, 3), last dim strided
    weights = torch.randn(4, 5, shapes.count, dtype=torch.float64)
    (signed_distance(shapes, points) * weights).sum().backward()
    dense = points.detach().contiguous().requires_grad_(True)
    (signed_distance(shapes, dense) * weights).sum().backward()
    torch.testing.assert_close(points.grad, dense.grad)
    torch.testing.assert_close(signed_distance(shapes, points), signed_distance(shapes, dense))


def test_gradients_with_empty_kinds():
    points = torch.randn(4, 5, 3, requires_grad=True)
    only_spheres = Shapes.build(spheres=[((0, 0, 0), 0.5)])
    signed_distance(only_spheres, points).sum().backward()
    torch.testing.assert_close(points.grad, points.detach() / points.detach().norm(dim=-1, keepdim=True))
    points.grad = None
    signed_distance(Shapes.build(), points).sum().backward()
    torch.testing.assert_close(points.grad, torch.zeros(4, 5, 3))
    no_points = torch.zeros(0, 3, requires_grad=True)
    d = signed_distance(Shapes.build(**MIXED), no_points)
    assert d.shape == (0, 3)
    d.sum().backward()
    assert no_points.grad.shape == (0, 3)


def test_double_backward_and_shape_gradients_are_refused():
    shapes = Shapes.build(**MIXED, dtype=torch.float64)
    x = torch.randn(6, 3, dtype=torch.float64, requires_grad=True)
    (grad,) = torch.autograd.grad(signed_distance(shapes, x).sum(), x, create_graph=True)
    with pytest.raises(RuntimeError):
        grad.sum().backward()

    radius = shapes.sphere_radius.clone().requires_grad_(True)
    trainable = Shapes(**{**vars(shapes), "sphere_radius": radius})
    with pytest.raises(ValueError, match="Shapes"):
        signed_distance(trainable, x)
    with torch.no_grad():  # distances alone are fine
        torch.testing.assert_close(signed_distance(trainable, x), signed_distance(shapes, x))


# --- quaternions ----------------------------------------------------------------------

quaternions = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda q: np.linalg.norm(q) > 0.1)


@settings(max_examples=200, deadline=None)
@given(quaternions)
@example([1.0, 0.0, 0.0, 0.0])  # 180 deg rotations: w = 0, Shepperd must pick x, y or z
@example([0.0, 1.0, 0.0, 0.0])
@example([0.0, 0.0, 1.0, 0.0])
@example([1.0, 1.0, 0.0, 0.0])
@example([0.0, 0.0, 0.0, -1.0])
def test_quaternion_round_trip(q):
    q = torch.tensor(q, dtype=torch.float64)
    q = q / q.norm()
    matrix = quaternion_xyzw_to_matrix(q)
    torch.testing.assert_close(matrix @ matrix.T, torch.eye(3, dtype=torch.float64))
    assert torch.linalg.det(matrix).item() == pytest.approx(1.0)
    np.testing.assert_allclose(matrix.numpy(), Rotation.from_quat(q.numpy()).as_matrix(), atol=1e-12)
    back = matrix_to_quaternion_xyzw(matrix)
    assert back[3] >= 0
    sign = 1.0 if torch.dot(back, q) >= 0 else -1.0
    torch.testing.assert_close(back, sign * q, atol=1e-12, rtol=0)


def test_quaternion_order_and_batching():
    yaw = torch.tensor([0.0, 0.0, S45, S45])
    matrix = quaternion_xyzw_to_matrix(yaw)
    torch.testing.assert_close(matrix @ torch.tensor([1.0, 0, 0]), torch.tensor([0.0, 1, 0]))
    torch.testing.assert_close(quaternion_xyzw_to_matrix(3 * yaw), matrix)  # normalised first
    torch.testing.assert_close(matrix_to_quaternion_xyzw(matrix), yaw)

    q = torch.tensor(Rotation.random(24, random_state=5).as_quat()).reshape(2, 3, 4, 4)
    matrices = quaternion_xyzw_to_matrix(q)
    assert matrices.shape == (2, 3, 4, 3, 3)
    torch.testing.assert_close(quaternion_xyzw_to_matrix(matrix_to_quaternion_xyzw(matrices)), matrices)


# --- shapes, empty kinds, leading dims, bad inputs -----------------------------------


def test_empty_kinds_and_leading_dims():
    only_spheres = Shapes.build(spheres=[((0, 0, 0), 0.5), ((1, 0, 0), 0.1)])
    assert only_spheres.count == 2
    assert only_spheres.box_center.shape == (0, 3) and only_spheres.cyl_rotation.shape == (0, 3, 3)
    points = torch.randn(2, 3, 4, 5, 3)
    d = signed_distance(only_spheres, points)
    assert d.shape == (2, 3, 4, 5, 2)
    torch.testing.assert_close(d[..., 0], points.norm(dim=-1) - 0.5)

    nothing = Shapes.build()
    assert nothing.count == 0
    assert signed_distance(nothing, points).shape == (2, 3, 4, 5, 0)

    shapes = Shapes.build(**MIXED)
    flat = signed_distance(shapes, points.reshape(-1, 3))
    torch.testing.assert_close(signed_distance(shapes, points), flat.reshape(2, 3, 4, 5, 3))
    radii = torch.rand(5)  # one radius per robot sphere, the last leading dim
    torch.testing.assert_close(
        sphere_signed_distance(shapes, points, radii), signed_distance(shapes, points) - radii[:, None]
    )


def test_to_changes_dtype():
    shapes = Shapes.build(**MIXED)
    doubled = shapes.to(dtype=torch.float64)
    assert all(value.dtype == torch.float64 for value in vars(doubled).values())
    points = torch.randn(10, 3, dtype=torch.float64)
    torch.testing.assert_close(
        signed_distance(doubled, points).float(), signed_distance(shapes, points.float()), atol=1e-6, rtol=0
    )


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(boxes=[((0, 0), IDENTITY_XYZW, (1, 1, 1))]),  # 2-d centre
        dict(boxes=[((0, 0, 0), (0, 0, 1), (1, 1, 1))]),  # 3-component quaternion
        dict(boxes=[((0, 0, 0), (0, 0, 0, 0), (1, 1, 1))]),  # zero quaternion
        dict(boxes=[((0, 0, 0), IDENTITY_XYZW, (1, -1, 1))]),  # negative size
        dict(boxes=[((0, 0, float("nan")), IDENTITY_XYZW, (1, 1, 1))]),  # non-finite
        dict(cylinders=[((0, 0, 0), IDENTITY_XYZW, 0.5)]),  # missing height
        dict(cylinders=[((0, 0, 0), IDENTITY_XYZW, 0.5, 0.0)]),  # zero height
        dict(spheres=[((0, 0, 0), 0.0)]),  # zero radius
        dict(spheres=[1.0]),  # not a tuple
    ],
)
def test_build_rejects_bad_items(kwargs):
    with pytest.raises(ValueError):
        Shapes.build(**kwargs)


def test_rejects_bad_tensors():
    good = vars(Shapes.build(**MIXED))
    for name, value in [
        ("box_half_size", torch.ones(2, 3)),  # row count differs from box_center
        ("box_rotation", torch.ones(1, 3)),  # wrong trailing shape
        ("cyl_radius", torch.ones(1, dtype=torch.float64)),  # mixed dtypes
        ("sphere_radius", torch.ones(1, dtype=torch.int64)),  # not floating point
        ("sphere_center", np.zeros((1, 3))),  # not a tensor
    ]:
        with pytest.raises(ValueError, match=name):
            Shapes(**{**good, name: value})

    shapes = Shapes(**good)
    with pytest.raises(ValueError):
        signed_distance(shapes, torch.zeros(4, 2))
    with pytest.raises(ValueError):
        signed_distance(shapes, torch.zeros(4, 3, dtype=torch.float64))
    with pytest.raises(ValueError):
        sphere_signed_distance(shapes, torch.zeros(5, 3), torch.ones(4))
    with pytest.raises(ValueError):
        quaternion_xyzw_to_matrix(torch.zeros(3))
    with pytest.raises(ValueError):
        matrix_to_quaternion_xyzw(torch.zeros(4, 4))
