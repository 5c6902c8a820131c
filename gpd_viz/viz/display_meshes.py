"""Lighter robot meshes for the browser: one vertex-coloured mesh per link, decimated.

The Panda's visual meshes are ~103 k triangles in 41 textured pieces per robot, and the app
draws two robots. A browser without a GPU (software WebGL, as on a headless server) spends
about a second of CPU per frame on them, which caps a live run at about one frame a second
and keeps a core busy even while the page sits idle (viser redraws once a second). Baking
each piece's texture into vertex colours, merging a link's pieces and decimating the large
ones leaves ~22 k triangles that look the same at the app's scale.
"""

from __future__ import annotations

import fast_simplification
import numpy as np
import trimesh
import yourdfpy

KEEP = 0.2  # fraction of a link's triangles kept
MIN_FACES = 1000  # links this small are kept whole: decimating them tears thin parts


def vertex_colors(mesh: trimesh.Trimesh) -> np.ndarray:
    """(V, 4) uint8 RGBA per vertex: the texture sampled at the vertex's UV, else the material or mesh colour."""
    visual = mesh.visual
    if isinstance(visual, trimesh.visual.TextureVisuals):
        material = visual.material
        image = getattr(material, "image", None)
        if image is not None and visual.uv is not None:
            return np.asarray(trimesh.visual.color.uv_to_color(visual.uv, image), dtype=np.uint8)
        color = np.asarray(getattr(material, "main_color", (200, 200, 200, 255)), dtype=np.uint8)
        return np.tile(color, (len(mesh.vertices), 1))
    return np.asarray(visual.vertex_colors, dtype=np.uint8)


def decimate(mesh: trimesh.Trimesh, keep: float) -> trimesh.Trimesh:
    """Quadric decimation to ``keep`` of the faces; each new vertex takes the colour of a vertex merged into it."""
    _, _, collapses = fast_simplification.simplify(
        mesh.vertices, mesh.faces, target_reduction=1.0 - keep, return_collapses=True
    )
    points, faces, new_index = fast_simplification.replay_simplification(mesh.vertices, mesh.faces, collapses)
    colors = np.empty((len(points), 4), dtype=np.uint8)
    colors[new_index] = mesh.visual.vertex_colors  # (V_old,) -> new vertex: one of its merged vertices' colours
    return trimesh.Trimesh(points, faces, vertex_colors=colors, process=False)


def lighten(urdf: yourdfpy.URDF, keep: float = KEEP, min_faces: int = MIN_FACES) -> yourdfpy.URDF:
    """Replace the visual scene's pieces by one mesh per link, in place; returns ``urdf``.

    Each piece is moved into its link's frame (its fixed offset from the URDF's origin tags), so the
    merged mesh hangs from the link frame exactly where its pieces were and joint motion is unchanged.
    """
    scene = urdf.scene
    graph = scene.graph
    pieces: dict[str, list[tuple[str, trimesh.Trimesh]]] = {}
    for node in graph.nodes_geometry:
        link = graph.transforms.parents[node]
        offset, name = graph.get(frame_to=node, frame_from=link)
        source = scene.geometry[name]
        piece = trimesh.Trimesh(source.vertices, source.faces, vertex_colors=vertex_colors(source), process=False)
        piece.apply_transform(offset)
        pieces.setdefault(link, []).append((name, piece))
    for link, parts in pieces.items():
        merged = trimesh.util.concatenate([piece for _, piece in parts])
        if len(merged.faces) > min_faces:
            merged = decimate(merged, max(keep, min_faces / len(merged.faces)))
        scene.delete_geometry([name for name, _ in parts])
        scene.add_geometry(merged, node_name=f"{link}_visual", geom_name=f"{link}_visual", parent_node_name=link)
    return urdf
