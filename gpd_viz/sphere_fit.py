"""Fit a robot's collision spheres to the convex hulls of its URDF collision meshes.

    python -m gpd_viz.sphere_fit [URDF] [--out FILE] [--excess 0.01]   # default: the Panda, the shipped file

pybullet collides each collision mesh as its convex hull, so every sphere set covers the hulls: each hull
point lies inside a sphere of its link (``tests/test_robot.py`` checks this on a fresh sample). Two sets:

- **obstacle spheres**, which reach at most ``excess`` past their link's hull. A ball centred at an interior
  point c with radius ``D(c) + e``, where ``D(c)`` is c's distance to the hull's boundary, lies within e of
  the ball of radius ``D(c)``, which is inside the hull: its excess is at most e. A greedy set cover picks
  such balls from candidate centres (interior samples and surface points) until they cover a dense surface
  sample. Covering the surface suffices: an obstacle reaching the hull crosses its surface. Each link's
  spheres are then split into clusters of a few neighbours, the groups the guides' broad phase bounds.
- **self spheres**, a few per link (k-means, then each shrunk to the smallest ball around its points),
  coarse but cheap: the self-collision pairs grow with the square of their count.

:func:`report` measures what a set costs: per link its sphere count and its largest excess, found by
sampling each sphere's surface and taking the distance to the hull.
"""

from __future__ import annotations

import argparse
import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from .writable import check_writable

EXCESS = 0.01  # m: how far an obstacle sphere may reach past its link's hull
COVER_POINTS = 6000  # surface samples per link that the obstacle spheres must cover
CANDIDATES = 6000  # interior candidate centres per link
PAD = 0.0005  # m: the obstacle spheres' growth past their cover, for surface points between samples
CLUSTER = 8  # obstacle spheres per broad-phase group, about
SELF_MARGIN = 0.002  # m added to every self sphere, covering the gaps between sampled points
# Self spheres per link of the Panda: more where the link is long or close to the work (hand, wrist).
PANDA_SELF_COUNTS = {
    "panda_link0": 4,
    "panda_link1": 5,
    "panda_link2": 5,
    "panda_link3": 5,
    "panda_link4": 5,
    "panda_link5": 7,
    "panda_link6": 5,
    "panda_link7": 4,
    "panda_hand": 6,
    "panda_leftfinger": 2,
    "panda_rightfinger": 2,
}

Ball = tuple[np.ndarray, float]  # centre (3,) in the link frame, radius, metres


@dataclass(frozen=True)
class LinkReport:
    """What one link's sphere sets cost and how far they reach past its hull."""

    link: str
    obstacle_spheres: int
    obstacle_excess: float  # m, the largest distance of a sphere point from the hull
    self_spheres: int
    self_excess: float


def collision_hulls(urdf: Path) -> dict[str, trimesh.Trimesh]:
    """Convex hull of each link's collision meshes, in the link frame. Links without collision meshes are
    left out; a collision mesh file that cannot be read is an error naming the link and the file."""
    try:
        root = ET.parse(urdf).getroot()
    except (OSError, ET.ParseError) as e:
        raise ValueError(f"{urdf}: cannot read the URDF ({e})") from None
    hulls = {}
    for link in root.iter("link"):
        parts = []
        for col in link.findall("collision"):
            mesh_el = col.find("geometry/mesh")
            if mesh_el is None or not mesh_el.get("filename"):
                continue
            filename = urdf.parent / mesh_el.get("filename").replace("package://", "")
            try:
                mesh = trimesh.load(filename, force="mesh")
            except Exception as e:  # trimesh raises many kinds for unreadable files
                name = link.get("name")
                raise ValueError(f"{urdf}: link {name!r}: cannot load collision mesh {filename} ({e})") from None
            scale = [float(v) for v in mesh_el.get("scale", "1 1 1").split()]
            mesh.apply_scale(scale)
            origin = col.find("origin")
            if origin is not None:
                xyz = [float(v) for v in origin.get("xyz", "0 0 0").split()]
                rpy = [float(v) for v in origin.get("rpy", "0 0 0").split()]
                transform = trimesh.transformations.euler_matrix(*rpy, axes="sxyz")
                transform[:3, 3] = xyz
                mesh.apply_transform(transform)
            parts.append(mesh.vertices)
        if parts:
            hulls[link.get("name")] = trimesh.convex.convex_hull(np.concatenate(parts))
    if not hulls:
        raise ValueError(f"{urdf}: no link has a collision mesh to fit spheres to")
    return hulls


def _planes(hull: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    """The hull's facet planes n . x <= d: normals (F, 3) and offsets (F,)."""
    normals = hull.face_normals
    return normals, (normals * hull.triangles[:, 0]).sum(1)


def _depth(hull: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """(N, 3) -> (N,) distance of each point inside the hull to its boundary (negative outside)."""
    normals, offsets = _planes(hull)
    return (offsets[None] - points @ normals.T).min(1)


def _surface(hull: trimesh.Trimesh, count: int, seed: int) -> np.ndarray:
    return np.concatenate([hull.vertices, trimesh.sample.sample_surface(hull, count, seed=seed)[0]])


def fit_obstacle_spheres(hull: trimesh.Trimesh, excess: float = EXCESS, seed: int = 0) -> list[Ball]:
    """Spheres covering the hull's surface, each within ``excess`` of the hull (see the module docstring).

    The cover is found on a sample of the surface, with radii ``PAD`` under the bound; points of denser
    fresh samples that it leaves out join the sample until none is left out, and the spheres then grow by
    ``PAD`` for the points between samples.
    """
    rng = np.random.default_rng(seed)
    points = _surface(hull, COVER_POINTS, seed)
    lo, hi = hull.bounds
    inner = rng.uniform(lo, hi, size=(CANDIDATES * 4, 3))
    inner = inner[_depth(hull, inner) > 0][:CANDIDATES]
    candidates = np.concatenate([inner, hull.vertices, points[len(hull.vertices) :: 3]])
    chosen: list[int] = []
    for round_ in range(12):
        radii = np.maximum(_depth(hull, candidates), 0.0) + excess - PAD
        alone = points[_outside(points, candidates, radii) > 0]  # at a small excess no candidate may reach them
        candidates, radii = (
            np.concatenate([candidates, alone]),
            np.concatenate([radii, np.full(len(alone), excess - PAD)]),
        )
        chosen = _greedy_cover(points, candidates, radii, chosen)
        check = trimesh.sample.sample_surface(hull, 4 * COVER_POINTS, seed=seed + 1 + round_)[0]
        outside = _outside(check, candidates[chosen], radii[chosen])
        if outside.max() <= PAD / 2:  # the growth by PAD leaves room for points between the samples
            return [(candidates[k], float(radii[k] + PAD)) for k in chosen]
        missed = check[outside > PAD / 4]
        points = np.concatenate([points, missed])
        candidates = np.concatenate([candidates, missed])  # each covers itself
    raise ValueError(f"cannot cover the hull within {excess} m: fresh surface samples stay uncovered")


def _greedy_cover(points: np.ndarray, centers: np.ndarray, radii: np.ndarray, chosen: list[int]) -> list[int]:
    """Add to ``chosen`` (indices into the candidate balls) the ball covering most uncovered points, until
    all points are covered."""
    sq = (points * points).sum(1)[:, None] + (centers * centers).sum(1)[None] - 2 * points @ centers.T
    covers = sq <= (radii * radii)[None]  # (P, C)
    left, chosen = ~covers[:, chosen].any(1), list(chosen)
    while left.any():
        gain = covers[left].sum(0)
        best = int(gain.argmax())
        if gain[best] == 0:
            raise ValueError("no candidate sphere covers the remaining surface points")
        chosen.append(best)
        left &= ~covers[:, best]
    count = covers[:, chosen].sum(1)  # greedy leaves early picks that later ones made redundant: drop them
    kept = []
    for k in chosen:
        if (count[covers[:, k]] > 1).all():
            count -= covers[:, k]
        else:
            kept.append(k)
    return kept


def _outside(points: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(P,) how far each point lies outside every ball (negative inside one)."""
    out = np.empty(len(points))
    for start in range(0, len(points), 4096):
        chunk = points[start : start + 4096]
        out[start : start + 4096] = (np.linalg.norm(chunk[:, None] - centers[None], axis=-1) - radii[None]).min(1)
    return out


def clusters(balls: list[Ball], size: int = CLUSTER) -> list[int]:
    """A cluster label per sphere: k-means on the centres into about ``size`` spheres each, the broad
    phase's groups (a group is bounded by one ball, so its members should be close together)."""
    label, _ = _kmeans(np.stack([b[0] for b in balls]), max(1, round(len(balls) / size)))
    _, label = np.unique(label, return_inverse=True)  # no empty clusters
    return label.tolist()


def _kmeans(points: np.ndarray, k: int, iterations: int = 50) -> tuple[np.ndarray, np.ndarray]:
    """Labels (N,) and means (k, 3) of k-means on points (N, 3), started from k equal runs of the points
    along their principal axis (deterministic)."""
    order = np.argsort(points @ np.linalg.svd(points - points.mean(0), full_matrices=False)[2][0])
    means = np.stack([points[chunk].mean(0) for chunk in np.array_split(order, k)])
    for _ in range(iterations):
        label = ((points[:, None] - means[None]) ** 2).sum(-1).argmin(1)
        means = np.stack([points[label == j].mean(0) if (label == j).any() else means[j] for j in range(k)])
    return label, means


def enclosing_ball(points: np.ndarray, iterations: int = 400) -> Ball:
    """Approximately the smallest ball holding the points (Badoiu-Clarkson)."""
    c = points.mean(0)
    for i in range(1, iterations + 1):
        far = points[np.argmax(((points - c) ** 2).sum(1))]
        c = c + (far - c) / (i + 1)
    return c, float(np.sqrt(((points - c) ** 2).sum(1)).max())


def fit_self_spheres(hull: trimesh.Trimesh, k: int, seed: int = 0) -> list[Ball]:
    """k spheres covering the hull: k-means on its surface, then alternate between giving each point to the
    sphere that covers it with the most room and shrinking each sphere to the smallest ball around its points."""
    points = np.concatenate([hull.vertices, trimesh.sample.sample_surface(hull, 20000, seed=seed)[0]])
    label, centers = _kmeans(points, k)
    for _ in range(30):  # shrink
        balls = [enclosing_ball(points[label == j]) if (label == j).any() else (centers[j], 0.0) for j in range(k)]
        c = np.stack([b[0] for b in balls])
        r = np.array([b[1] for b in balls])
        room = np.sqrt(((points[:, None] - c[None]) ** 2).sum(-1)) - r[None]
        label = room.argmin(1)
    balls = [enclosing_ball(points[label == j]) for j in range(k) if (label == j).any()]
    return [(c, r + SELF_MARGIN) for c, r in balls]


def self_count(hull: trimesh.Trimesh) -> int:
    """Self spheres for a link without a set count: one per 5 cm of its longest side, 2 to 7."""
    return int(np.clip(round(float(hull.extents.max()) / 0.05), 2, 7))


def excess_of(hull: trimesh.Trimesh, balls: list[Ball], directions: int = 600) -> float:
    """The largest distance of a point of the balls from the hull: the distance to a convex set is convex,
    so it peaks on the balls' surfaces, sampled in ``directions`` directions each."""
    v = np.random.default_rng(0).normal(size=(directions, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    points = np.concatenate([c + r * v for c, r in balls])
    points = points[_depth(hull, points) < 0]  # outside
    if not len(points):
        return 0.0
    return float(trimesh.proximity.closest_point(hull, points)[1].max())


MAX_EXCESS = 0.1  # m: past this the spheres stand for a far larger arm than the URDF's


def check_excess(excess: float | None) -> None:
    """ValueError unless ``excess`` is None (the coarse set) or a reach the fit can meet."""
    if excess is not None and not PAD < excess <= MAX_EXCESS:  # nan compares false: refused too
        raise ValueError(
            f"--excess: must be more than {PAD} and at most {MAX_EXCESS} m (0.01: 1 cm past the hulls), got {excess}"
        )


def fit_robot(
    urdf: Path, excess: float | None = EXCESS, self_counts: dict[str, int] | None = None
) -> dict[str, dict[str, list[Ball]]]:
    """Both sets for every link with a collision mesh: ``{"obstacle": {link: balls}, "self": {link: balls}}``.
    With ``excess`` None the obstacle set is the coarse self set."""
    check_excess(excess)
    hulls = collision_hulls(urdf)
    counts = self_counts or {}
    unknown = sorted(set(counts) - set(hulls))
    if unknown:
        raise ValueError(f"{urdf}: no link {unknown[0]!r} with a collision mesh")
    coarse = {name: fit_self_spheres(hull, counts.get(name) or self_count(hull)) for name, hull in hulls.items()}
    if excess is None:
        return {"obstacle": coarse, "self": coarse}
    fine = {}
    for name, hull in hulls.items():
        try:
            fine[name] = fit_obstacle_spheres(hull, excess)
        except ValueError as e:
            raise ValueError(f"{urdf}: link {name!r}: {e}") from None
    return {"obstacle": fine, "self": coarse}


def report(urdf: Path, sets: dict[str, dict[str, list[Ball]]]) -> list[LinkReport]:
    """Per link: sphere counts and largest excess over the hull, for both sets."""
    hulls = collision_hulls(urdf)
    return [
        LinkReport(
            link,
            len(sets["obstacle"][link]),
            excess_of(hull, sets["obstacle"][link]),
            len(sets["self"][link]),
            excess_of(hull, sets["self"][link]),
        )
        for link, hull in hulls.items()
    ]


def sphere_document(urdf: Path, sets: dict[str, dict[str, list[Ball]]], excess: float | None) -> dict:
    """The sphere file's content: both sets per link frame (obstacle spheres with their cluster label)."""

    def ball(c: np.ndarray, r: float) -> dict:
        return {"center": [round(float(v), 5) for v in c], "radius": round(float(r), 5)}

    obstacle = {}
    for link, balls in sets["obstacle"].items():
        labels = clusters(balls) if excess is not None else [0] * len(balls)
        obstacle[link] = [{**ball(c, r), "cluster": k} for (c, r), k in zip(balls, labels)]
    reach = f"reach at most {excess} m past the hulls" if excess is not None else "are the coarse self spheres"
    return {
        "about": f"Collision spheres of {urdf.name}, per link frame, metres, generated by python -m "
        f"gpd_viz.sphere_fit. They cover the convex hulls of the collision meshes. Obstacle spheres {reach}; "
        "self spheres are a coarse set for self-collision pairs.",
        "obstacle_spheres": obstacle,
        "self_spheres": {link: [ball(c, r) for c, r in balls] for link, balls in sets["self"].items()},
    }


def format_report(rows: list[LinkReport]) -> str:
    lines = [f"{'link':20s} {'obstacle':>8s} {'excess mm':>9s} {'self':>5s} {'excess mm':>9s}"]
    for r in rows:
        lines.append(
            f"{r.link:20s} {r.obstacle_spheres:8d} {r.obstacle_excess * 1000:9.1f} "
            f"{r.self_spheres:5d} {r.self_excess * 1000:9.1f}"
        )
    obstacle, self_spheres = sum(r.obstacle_spheres for r in rows), sum(r.self_spheres for r in rows)
    lines.append(f"{'total':20s} {obstacle:8d} {'':9s} {self_spheres:5d}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    from .robot import FINE_SPHERES_FILE, SPHERES_FILE, panda_urdf_path

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("urdf", type=Path, nargs="?", help="the robot's URDF (default: the Panda)")
    parser.add_argument("--out", type=Path, help=f"where to write (default for the Panda: {FINE_SPHERES_FILE.name})")
    parser.add_argument("--excess", type=float, default=EXCESS, help="m an obstacle sphere may reach past its hull")
    parser.add_argument(
        "--coarse-obstacles",
        action="store_true",
        help=f"obstacle spheres = the coarse self set (the Panda's default: {SPHERES_FILE.name})",
    )
    args = parser.parse_args(argv)
    excess = None if args.coarse_obstacles else args.excess
    if args.urdf is None:
        urdf, counts = panda_urdf_path(), PANDA_SELF_COUNTS
        out = args.out or (SPHERES_FILE if excess is None else FINE_SPHERES_FILE)
    elif args.out is None:
        parser.error("--out is needed with a URDF of your own")
    else:
        urdf, out, counts = args.urdf, args.out, None
    try:
        check_excess(excess)
        check_writable(out, "--out", example="spheres.json")  # before minutes of fitting
        sets = fit_robot(urdf, excess, counts)
        text = format_report(report(urdf, sets))
        out.write_text(json.dumps(sphere_document(urdf, sets, excess), indent=1) + "\n")
        out.with_suffix(".txt").write_text(text + "\n")
    except (ValueError, OSError) as e:
        parser.exit(2, f"error: {e}\n")
    print(text)
    print(f"wrote {out} and {out.with_suffix('.txt')}")


if __name__ == "__main__":
    main()
