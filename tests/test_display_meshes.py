"""The browser's light Panda meshes stand where the full visual meshes stand, at any configuration."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from gpd_viz.robot import Robot, panda_urdf_path
from gpd_viz.viz.display_meshes import MIN_FACES, lighten, vertex_colors
from gpd_viz.viz.scene_view import read_urdf, urdf_configuration


@pytest.fixture(scope="module")
def models():
    path = str(panda_urdf_path())
    return read_urdf(path), lighten(read_urdf(path))


def world_meshes(urdf, joints: np.ndarray) -> dict[str, trimesh.Trimesh]:
    """Each link's visual geometry in the world frame at ``joints`` (7 arm joints, fingers open 4 cm)."""
    urdf.update_cfg(urdf_configuration(urdf, joints, 0.04))
    graph, links = urdf.scene.graph, {}
    for node in graph.nodes_geometry:
        pose, name = graph[node]
        piece = urdf.scene.geometry[name].copy().apply_transform(pose)
        links.setdefault(graph.transforms.parents[node], []).append(piece)
    return {link: trimesh.util.concatenate(parts) for link, parts in links.items()}


def test_one_vertex_coloured_mesh_per_link_and_a_fifth_of_the_triangles(models):
    full, light = models
    faces = lambda urdf: sum(len(m.faces) for m in urdf.scene.geometry.values())  # noqa: E731
    assert len(light.scene.geometry) == len(world_meshes(full, np.zeros(7))) == 11
    assert faces(light) < 0.25 * faces(full), (faces(light), faces(full))
    for link, mesh in world_meshes(full, np.zeros(7)).items():
        light_mesh = light.scene.geometry[f"{link}_visual"]
        if len(mesh.faces) <= MIN_FACES:
            assert len(light_mesh.faces) == len(mesh.faces), link  # small links are kept whole
    # The colours come from the textures: a white arm with grey joints and parts, not one flat colour.
    colors = np.concatenate([m.visual.vertex_colors for m in light.scene.geometry.values()])
    assert colors.shape[1] == 4 and (colors[:, 3] == 255).all()
    brightness = colors[:, :3].mean(axis=1)
    assert (brightness > 200).mean() > 0.3 and (brightness < 160).mean() > 0.1


@pytest.mark.parametrize("seed", [0, 1])
def test_light_links_lie_on_the_full_meshes_at_random_configurations(models, seed):
    full, light = models
    rng = np.random.default_rng(seed)
    robot = Robot()
    joints = rng.uniform(robot.lower.numpy(), robot.upper.numpy())
    full_links, light_links = world_meshes(full, joints), world_meshes(light, joints)
    assert set(full_links) == set(light_links)
    for link, mesh in full_links.items():
        small = light_links[link]
        np.testing.assert_allclose(small.bounds, mesh.bounds, atol=0.005, err_msg=link)
        # Points on the light surface are on the full one (decimation moves the surface by millimetres).
        points = small.sample(300, seed=seed)
        _, distance, _ = trimesh.proximity.closest_point(mesh, points)
        assert np.quantile(distance, 0.95) < 0.003 and distance.max() < 0.01, (link, distance.max())


def test_texture_is_sampled_at_each_vertex():
    """A textured quad, left half black and right half white: its vertices take the texel under their UV."""
    from PIL import Image

    image = Image.fromarray(np.concatenate([np.zeros((4, 2, 3)), np.full((4, 2, 3), 255)], axis=1).astype(np.uint8))
    quad = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 3]], process=False)
    material = trimesh.visual.material.SimpleMaterial(image=image)
    quad.visual = trimesh.visual.TextureVisuals(uv=[[0.1, 0.5], [0.9, 0.5], [0.9, 0.5], [0.1, 0.5]], material=material)
    np.testing.assert_array_equal(vertex_colors(quad)[:, 0], [0, 255, 255, 0])
