import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from gpd_viz._silence import import_pybullet, silenced
from gpd_viz.geometry import matrix_to_quaternion_xyzw
from gpd_viz.robot import FINE_SPHERES_FILE, SPHERES_FILE, Robot, panda_urdf_path, read_chain
from gpd_viz.sphere_fit import EXCESS, collision_hulls, excess_of


def random_q(robot, n, seed=0):
    g = torch.Generator().manual_seed(seed)
    return robot.lower + (robot.upper - robot.lower) * torch.rand(n, robot.dof, generator=g, dtype=robot.dtype)


def other_arm(name: str) -> Path:
    import pybullet_data

    return Path(pybullet_data.getDataPath()) / name


XARM6, IIWA = "xarm/xarm6_robot.urdf", "kuka_iiwa/model.urdf"


def test_fk_matches_pytorch_kinematics():
    import pytorch_kinematics as pk

    robot = Robot(finger_opening=0.065)
    q = random_q(robot, 200)
    with silenced():
        chain = pk.build_chain_from_urdf(panda_urdf_path().read_bytes())
    ref = chain.forward_kinematics(torch.cat([q, torch.full((200, 2), 0.065)], dim=1))
    ours = robot.link_transforms(q)
    assert ours.shape == (200, len(robot.link_names), 4, 4)
    for k, name in enumerate(robot.link_names):
        assert torch.allclose(ours[:, k], ref[name].get_matrix(), atol=2e-6), name


def test_fk_matches_pybullet_link_frames():
    pb = import_pybullet()
    robot = Robot(finger_opening=0.04, dtype=torch.float64)
    client = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(panda_urdf_path()), useFixedBase=True, physicsClientId=client)
        index = {
            pb.getJointInfo(body, j, physicsClientId=client)[12].decode(): j
            for j in range(pb.getNumJoints(body, physicsClientId=client))
        }
        for q in random_q(robot, 20, seed=1):
            for j, v in enumerate(q.tolist()):
                pb.resetJointState(body, j, v, physicsClientId=client)
            for finger in (9, 10):
                pb.resetJointState(body, finger, 0.04, physicsClientId=client)
            ours = robot.link_transforms(q)
            for name in ("panda_link3", "panda_link7", "panda_hand", "panda_leftfinger", "panda_rightfinger"):
                state = pb.getLinkState(body, index[name], computeForwardKinematics=True, physicsClientId=client)
                t = ours[robot.link_index(name)]
                assert np.allclose(t[:3, 3].numpy(), state[4], atol=1e-6), name
                quat = matrix_to_quaternion_xyzw(t[:3, :3]).numpy()
                assert min(np.abs(quat - state[5]).max(), np.abs(quat + state[5]).max()) < 1e-6, name
    finally:
        pb.disconnect(client)


def test_batch_shapes_and_devices():
    robot = Robot()
    q = random_q(robot, 6).reshape(2, 3, 7)
    assert robot.spheres(q).shape == (2, 3, len(robot.sphere_radii), 3)
    assert robot.link_pose(q).shape == (2, 3, 4, 4)
    with pytest.raises(ValueError, match=r"\(\.\.\., 7\)"):
        robot.link_transforms(torch.zeros(3, 6))


def test_jacobian_matches_finite_differences():
    robot = Robot(dtype=torch.float64)
    q = random_q(robot, 5, seed=2)
    pose, jac = robot.jacobian(q)
    eps = 1e-6
    for i in range(7):
        dq = torch.zeros(7, dtype=torch.float64)
        dq[i] = eps
        plus, minus = robot.link_pose(q + dq), robot.link_pose(q - dq)
        v = (plus[:, :3, 3] - minus[:, :3, 3]) / (2 * eps)
        dr = (plus[:, :3, :3] - minus[:, :3, :3]) / (2 * eps) @ pose[:, :3, :3].transpose(-1, -2)
        w = torch.stack([dr[:, 2, 1], dr[:, 0, 2], dr[:, 1, 0]], dim=-1)  # skew part: angular velocity
        assert torch.allclose(jac[:, :3, i], v, atol=1e-6) and torch.allclose(jac[:, 3:, i], w, atol=1e-6)


def test_sphere_gradients_match_finite_differences():
    robot = Robot(dtype=torch.float64)
    q = random_q(robot, 3, seed=3).requires_grad_(True)
    weights = torch.randn(3, len(robot.sphere_radii), 3, dtype=torch.float64)
    assert torch.autograd.gradcheck(lambda x: (robot.spheres(x) * weights).sum(), (q,))


@pytest.mark.parametrize("path", [SPHERES_FILE, FINE_SPHERES_FILE], ids=["coarse", "1cm"])
def test_spheres_cover_the_collision_hulls(path):
    """Every point of each link's collision hull (as pybullet collides it) lies inside a sphere of that link,
    in both sets of both shipped models; the 1 cm model's obstacle spheres reach at most 1 cm past the hull."""
    import trimesh

    robot = Robot(dtype=torch.float64, spheres=path)
    hulls = collision_hulls(panda_urdf_path())
    data = json.loads(path.read_text())
    for key in ("obstacle_spheres", "self_spheres"):
        spheres = data[key]
        assert set(spheres) == set(hulls)
        for link, hull in hulls.items():
            points = np.concatenate([hull.vertices, trimesh.sample.sample_surface(hull, 5000, seed=123)[0]])
            centers = np.array([s["center"] for s in spheres[link]])
            radii = np.array([s["radius"] for s in spheres[link]])
            outside = (np.linalg.norm(points[:, None] - centers[None], axis=-1) - radii[None]).min(axis=1)
            assert outside.max() <= 1e-4, f"{key}, {link}: a hull point is {outside.max() * 1000:.2f} mm outside"
            if key == "obstacle_spheres" and path == FINE_SPHERES_FILE:
                excess = excess_of(hull, list(zip(centers, radii)))
                assert excess <= EXCESS + 1e-4, f"{link}: obstacle spheres reach {excess * 1000:.1f} mm past the hull"
    moving = {k: v for k, v in data["obstacle_spheres"].items() if k != "panda_link0"}  # the base never moves
    assert robot.obstacle_spheres == sum(len(v) for v in moving.values())
    coarse = sum(len(v) for v in data["self_spheres"].values())
    shared = data["self_spheres"] == {
        k: [{"center": s["center"], "radius": s["radius"]} for s in v] for k, v in data["obstacle_spheres"].items()
    }
    assert shared == (path == SPHERES_FILE)  # one set: the self pairs use the obstacle spheres (and the base's)
    assert len(robot.sphere_radii) == (coarse if shared else robot.obstacle_spheres + coarse)
    assert "panda_link0" not in {robot.link_names[k] for k in robot.sphere_link[: robot.obstacle_spheres].tolist()}


def test_the_kernel_description_is_the_robots():
    """Robot takes its constants from its KernelRobot, rounded to its dtype (so both see the same robot)."""
    robot = Robot()
    kernel = robot.kernel_robot
    assert kernel.joints == 7 and kernel.parent.tolist() == robot.link_parents
    assert np.array_equal(kernel.sphere_center, robot.sphere_local.double().numpy())
    assert np.array_equal(kernel.anchors, robot.anchors.numpy()) and len(kernel.anchors) == len(kernel.group_start) - 1
    assert np.array_equal(kernel.origin_rotation.astype(np.float32), kernel.origin_rotation)  # float32 values
    assert not np.array_equal(Robot(dtype=torch.float64).kernel_robot.origin_position, kernel.origin_position)
    arm = [kernel.joint.tolist().index(j) for j in range(7)]
    assert [robot.link_names[f] for f in arm] == [f"panda_link{j}" for j in range(1, 8)]


def test_unknown_links_are_named():
    with pytest.raises(ValueError, match="unknown link 'gripper'; links: panda_link0"):
        Robot().link_pose(torch.zeros(7), "gripper")


def test_bad_urdf_path():
    with pytest.raises(FileNotFoundError, match="nowhere.urdf"):
        Robot("nowhere.urdf")


def test_the_chain_comes_from_the_urdf():
    panda = read_chain(panda_urdf_path())
    assert panda.joints == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert (panda.tool_link, panda.fingers) == ("panda_hand", ("panda_finger_joint1", "panda_finger_joint2"))
    assert panda.limits[3] == (-3.1416, 0.0)  # the URDF's: joint 4 bends one way only
    xarm = read_chain(other_arm(XARM6))  # its file has transmissions that the kinematics parser cannot read
    assert (xarm.dof, xarm.joints[-1], xarm.tool_link, xarm.fingers) == (6, "joint6", "link6", ())
    iiwa = read_chain(other_arm(IIWA))
    assert (iiwa.dof, iiwa.tool_link) == (7, "lbr_iiwa_link_7")
    robot = Robot()
    assert (robot.joint_names, robot.dof, robot.tool_link) == (panda.joints, 7, "panda_hand")


@pytest.mark.parametrize("name", [XARM6, IIWA])
def test_fk_of_other_arms_matches_pybullet(name, tmp_path):
    """Another arm's tree, posed by its own joints: every link where pybullet puts it."""
    pb = import_pybullet()
    chain = read_chain(other_arm(name))
    spheres = {chain.tool_link: [{"center": [0.0, 0.0, 0.0], "radius": 0.05}]}
    (tmp_path / "spheres.json").write_text(json.dumps({"obstacle_spheres": spheres, "self_spheres": spheres}))
    robot = Robot(other_arm(name), dtype=torch.float64, spheres=tmp_path / "spheres.json")
    client = pb.connect(pb.DIRECT)
    try:
        with silenced():
            body = pb.loadURDF(str(other_arm(name)), useFixedBase=True, physicsClientId=client)
        joints = [
            pb.getJointInfo(body, j, physicsClientId=client)
            for j in range(pb.getNumJoints(body, physicsClientId=client))
        ]
        by_name = {info[1].decode(): j for j, info in enumerate(joints)}
        links = {info[12].decode(): j for j, info in enumerate(joints)}
        for q in random_q(robot, 10, seed=2):
            for joint, v in zip(robot.joint_names, q.tolist()):
                pb.resetJointState(body, by_name[joint], v, physicsClientId=client)
            ours = robot.link_transforms(q)
            for link, j in links.items():
                state = pb.getLinkState(body, j, computeForwardKinematics=True, physicsClientId=client)
                assert np.allclose(ours[robot.link_index(link)][:3, 3].numpy(), state[4], atol=1e-6), link
        assert robot.link_pose(q).shape == (4, 4) and robot.jacobian(q)[1].shape == (6, chain.dof)
    finally:
        pb.disconnect(client)


def test_a_urdf_the_planner_cannot_use_is_named(tmp_path):
    text = other_arm(XARM6).read_text()
    continuous = tmp_path / "continuous.urdf"
    continuous.write_text(
        text.replace('<joint name="joint1" type="revolute">', '<joint name="joint1" type="continuous">')
    )
    with pytest.raises(ValueError, match="continuous.urdf: continuous joint.s. 'joint1': the planner needs a finite"):
        read_chain(continuous)
    sliding = tmp_path / "sliding.urdf"
    sliding.write_text(text.replace('<joint name="joint2" type="revolute">', '<joint name="joint2" type="prismatic">'))
    with pytest.raises(ValueError, match="sliding.urdf: prismatic joint above 'link2' moves the arm"):
        read_chain(sliding)
    fixed = tmp_path / "fixed.urdf"
    fixed.write_text(text.replace('type="revolute"', 'type="fixed"'))
    with pytest.raises(ValueError, match="fixed.urdf: no revolute joint"):
        read_chain(fixed)
    broken = tmp_path / "broken.urdf"
    broken.write_text(text[: len(text) // 2])
    with pytest.raises(ValueError, match="broken.urdf: not XML"):
        read_chain(broken)
    joint2 = text[text.index('<parent link="link1"/>') : text.index('<axis xyz="0 0 1"/>', text.index("joint2"))]
    loop = '<joint name="back" type="fixed"><parent link="link3"/><child link="link1"/></joint></robot>'
    limits = 'lower="-2.059" upper="2.0944"'
    cases = [
        (
            "orphan",
            joint2,
            joint2.replace('parent link="link1"', 'parent link="lX"'),
            "joint 'joint2': parent link 'lX'",
        ),
        ("loop", "</robot>", loop, "link 'link1' is the child of two joints"),
        ("twice", "</robot>", '<link name="link2"/></robot>', "link 'link2' is defined twice"),
        ("axis", '<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>', "joint 'joint1': axis must not be zero"),
        (
            "origin",
            joint2,
            joint2.replace('xyz="0 0 0"', 'xyz="nan 0 0"'),
            "joint 'joint2': origin xyz must be 3 finite",
        ),
        ("reversed", limits, 'lower="2.0944" upper="-2.059"', "joint 'joint2': lower limit 2.0944 is not below upper"),
    ]
    for name, old, new, words in cases:
        assert old in text
        bad = tmp_path / f"{name}.urdf"
        bad.write_text(text.replace(old, new, 1))
        with pytest.raises(ValueError, match=f"{name}.urdf: {words}"):
            read_chain(bad)
    alone = tmp_path / "alone.urdf"
    alone.write_text('<robot name="alone"><link name="base"/></robot>')
    with pytest.raises(ValueError, match="alone.urdf: no joint: not an arm the planner can move"):
        read_chain(alone)
    # Two arms on one base: revolute joints on two branches.
    panda = panda_urdf_path().read_text()
    extra = (
        '<link name="second_arm"/><joint name="second_joint" type="revolute"><parent link="panda_link0"/>'
        '<child link="second_arm"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
    )
    two = tmp_path / "two.urdf"
    two.write_text(panda.replace("</robot>", extra + "</robot>"))
    with pytest.raises(ValueError, match="are on two branches: not a serial arm"):
        read_chain(two)


def arm_scene(**robot) -> dict:
    """A scene dict for the robot given (scene JSON's ``robot`` fields), Panda start and joint goal."""
    from gpd_viz.robot import READY

    return {"robot": robot, "obstacles": [], "start": list(READY), "goal": {"joints": list(READY)}}


def test_a_scene_names_its_robots_tool_and_spheres(tmp_path):
    from gpd_viz.robot import scene_robot
    from gpd_viz.scene import scene_from_dict, scene_to_dict

    scene = scene_from_dict(arm_scene(tool_link="panda_link8", attached=[BOX]))
    robot = scene_robot(scene, dtype=torch.float64)
    assert robot.tool_link == "panda_link8" and robot.attached[0].link == "panda_link8"  # held by the tool
    q = random_q(robot, 3)
    np.testing.assert_allclose(robot.link_pose(q), robot.link_transforms(q)[:, robot.link_index("panda_link8")])
    assert scene_from_dict(scene_to_dict(scene)) == scene
    assert Robot.of(robot.setup, dtype=torch.float64).setup == robot.setup  # the record rebuilds it
    # The default tool: the URDF's; a sphere file named relative to the scene's folder.
    (tmp_path / "mine.json").write_text(SPHERES_FILE.read_text())
    (tmp_path / "scene.json").write_text(json.dumps(arm_scene(spheres="mine.json")))
    from gpd_viz.scene import load_scene

    scene = load_scene(tmp_path / "scene.json")
    assert scene.robot.spheres == str(tmp_path / "mine.json")
    assert scene_robot(scene).tool_link == "panda_hand"


BOX = {"type": "box", "name": "held", "position": [0, 0, 0.1], "quaternion_xyzw": [0, 0, 0, 1], "size": [0.05] * 3}


@pytest.mark.parametrize(
    "change, field, message",
    [
        (lambda d: d["robot"].update(tool_link="panda_link3"), "robot.tool_link", "not carried by the last joint"),
        (lambda d: d["robot"].update(tool_link="nope"), "robot.tool_link", "no link 'nope' for the tool"),
        (lambda d: d["robot"].update(attached=[{**BOX, "link": "nope"}]), "robot.attached[0].link", "no link 'nope'"),
        (
            lambda d: d.update(goal={"position": [0.5, 0, 0.4], "quaternion_xyzw": [0, 1, 0, 0], "link": "nope"}),
            "goal.link",
            "no link 'nope'",
        ),
        (lambda d: d["robot"].update(urdf="nowhere.urdf"), "robot.urdf", "cannot read robot URDF"),
        (lambda d: d["robot"].update(spheres="nowhere.json"), "robot.spheres", "cannot read the sphere file"),
        # Another arm: its joint count is its URDF's, and it has no sphere file yet.
        (lambda d: d["robot"].update(urdf=str(other_arm(XARM6))), "start", "has 7 joint values, but the robot has 6"),
        (
            lambda d: d.update(robot={"urdf": str(other_arm(XARM6))}, start=[0.0] * 6, goal={"joints": [0.1] * 6}),
            "robot.spheres",
            "lacks .*needs a sphere file of its own: python -m gpd_viz.sphere_fit",
        ),
    ],
)
def test_a_scene_whose_robot_does_not_fit_names_the_field(change, field, message):
    from gpd_viz.robot import scene_robot
    from gpd_viz.scene import SceneError, scene_from_dict

    data = arm_scene()
    change(data)
    with pytest.raises(SceneError, match=message) as error:
        scene_robot(scene_from_dict(data, source="bad.json"))
    assert (error.value.source, error.value.field) == ("bad.json", field)


@pytest.mark.parametrize(
    "change, words",
    [
        (lambda d: d["obstacle_spheres"]["panda_link3"][0].update(center=[math.nan, 0, 0]), "nan is not a finite"),
        (lambda d: d["obstacle_spheres"]["panda_link3"][0].update(radius=math.inf), "inf is not a finite"),
        (lambda d: d["self_spheres"]["panda_link3"][0].update(radius="0.05"), "'0.05' is not a finite"),
        (lambda d: d["obstacle_spheres"]["panda_link3"][0].update(center=[True, 0, 0]), "True is not a finite"),
        (lambda d: d["obstacle_spheres"]["panda_link3"][0].update(radius=10**400), "int too large"),
        (
            lambda d: d.update(obstacle_spheres={"panda_link0": d["obstacle_spheres"]["panda_link0"]}),
            "obstacle_spheres: no sphere on a link that a joint moves",
        ),
    ],
)
def test_a_sphere_file_of_bad_numbers_is_named_with_its_link(tmp_path, change, words):
    from gpd_viz.robot import scene_robot
    from gpd_viz.scene import SceneError, scene_from_dict

    data = json.loads(SPHERES_FILE.read_text())
    change(data)
    (tmp_path / "bad.json").write_text(json.dumps(data))
    with pytest.raises(SceneError, match=words) as error:
        scene_robot(scene_from_dict(arm_scene(spheres=str(tmp_path / "bad.json"))))
    link = "" if "no sphere" in words else "panda_link3"
    assert f"{tmp_path / 'bad.json'}: " in str(error.value) and link in str(error.value), str(error.value)


def test_another_arms_scene_takes_its_joint_count_and_draws(tmp_path):
    """The xArm6 in a scene: 6 joint values, its own sphere file; the viewer's joint vector for it."""
    from gpd_viz.robot import scene_robot
    from gpd_viz.scene import scene_from_dict
    from gpd_viz.viz.scene_view import read_urdf, urdf_configuration

    chain = read_chain(other_arm(XARM6))
    spheres = {chain.tool_link: [{"center": [0.0, 0.0, 0.0], "radius": 0.05}]}
    (tmp_path / "spheres.json").write_text(json.dumps({"obstacle_spheres": spheres, "self_spheres": spheres}))
    data = {**arm_scene(urdf=str(other_arm(XARM6)), spheres=str(tmp_path / "spheres.json")), "start": [0.1] * 6}
    data["goal"] = {"joints": [0.2, 0.3, -0.4, 0.5, 0.6, 0.7]}
    robot = scene_robot(scene_from_dict(data))
    assert (robot.dof, robot.joint_names, robot.tool_link) == (6, chain.joints, "link6")
    urdf = read_urdf(str(other_arm(XARM6)))
    values = dict(zip(urdf.actuated_joint_names, urdf_configuration(urdf, data["goal"]["joints"], 0.0)))
    assert values == dict(zip(chain.joints, data["goal"]["joints"]))
    with pytest.raises(ValueError, match="7 joint values for a URDF with 6 arm joints: joint1, joint2"):
        urdf_configuration(urdf, [0.0] * 7, 0.0)


def hand_made_card(folder: Path) -> Path:
    """A prepared xArm6 folder written by hand (a one-sphere model): what ``robot prepare`` writes, without the
    minutes of fitting."""
    from gpd_viz.robot_card import CARD, FORMAT, SPHERES

    folder.mkdir(parents=True)
    spheres = {"link6": [{"center": [0.0, 0.0, 0.0], "radius": 0.05}]}
    (folder / SPHERES).write_text(json.dumps({"obstacle_spheres": spheres, "self_spheres": spheres}))
    chain = read_chain(other_arm(XARM6))
    card = {
        "format": FORMAT,
        "name": folder.name,
        "urdf": "pybullet_data:" + XARM6,
        "joints": list(chain.joints),
        "tool_link": chain.tool_link,
        "fingers": [],
        "ready": [0.1, 0.2, -0.3, 0.4, 0.5, 0.6],
    }
    (folder / CARD).write_text(json.dumps(card))
    return folder


def test_a_scene_takes_a_prepared_robot_by_its_folder(tmp_path):
    from gpd_viz.robot import robot_record, scene_robot
    from gpd_viz.robot_card import load_card
    from gpd_viz.scene import load_scene, scene_from_dict, scene_to_dict

    card = load_card(hand_made_card(tmp_path / "robots" / "xarm6"))
    assert card.urdf == other_arm(XARM6).resolve() and card.joints == read_chain(other_arm(XARM6)).joints
    scene = {"robot": {"card": "robots/xarm6"}, "obstacles": [], "start": [0.1] * 6, "goal": {"joints": [0.2] * 6}}
    (tmp_path / "scene.json").write_text(json.dumps(scene))
    loaded = load_scene(tmp_path / "scene.json")  # the card named relative to the scene's folder
    assert (loaded.robot.urdf, loaded.robot.spheres) == (str(card.urdf), str(card.spheres))
    robot = scene_robot(loaded)
    assert robot.dof == 6 and robot.ready == card.ready == (0.1, 0.2, -0.3, 0.4, 0.5, 0.6)  # the card's, not mid-limits
    assert scene_from_dict(scene_to_dict(loaded), source=loaded.source) == loaded
    assert robot_record(loaded.robot) == {"urdf": "pybullet_data:" + XARM6, "joints": list(card.joints)}


def test_a_card_that_does_not_fit_is_named(tmp_path):
    from gpd_viz.robot_card import CARD, load_card
    from gpd_viz.scene import SceneError, scene_from_dict

    with pytest.raises(FileNotFoundError, match="robot.json not found: prepare the robot with python -m gpd_viz robot"):
        load_card(tmp_path / "nowhere")
    folder = hand_made_card(tmp_path / "xarm6")
    card = json.loads((folder / CARD).read_text())
    (folder / CARD).write_text(json.dumps({**card, "joints": card["joints"][:5]}))
    with pytest.raises(ValueError, match="joints .* are not xarm6_robot.urdf's .*; prepare it again"):
        load_card(folder)
    (folder / CARD).write_text(json.dumps({**card, "ready": [0.0]}))
    with pytest.raises(ValueError, match="ready: 1 values for 6 joints"):
        load_card(folder)
    for value, shown in ((None, "None"), (float("nan"), "nan"), (100.0, "100.0"), (True, "True"), ("0", "'0'")):
        (folder / CARD).write_text(json.dumps({**card, "ready": [value] + card["ready"][1:]}))
        with pytest.raises(ValueError, match=rf"robot.json: ready\[0\]: must be a number within .*, got {shown}$"):
            load_card(folder)
    (folder / CARD).write_text("{ not json")
    with pytest.raises(ValueError, match="robot.json: not a readable card"):
        load_card(folder)
    data = {"obstacles": [], "start": [0.0] * 6, "goal": {"joints": [0.0] * 6}}
    with pytest.raises(SceneError, match="robot.card: .*robot.json not found"):
        scene_from_dict({**data, "robot": {"card": str(tmp_path / "nowhere")}})
    with pytest.raises(SceneError, match="robot.card: a prepared robot names its URDF and spheres itself"):
        scene_from_dict({**data, "robot": {"card": str(folder), "urdf": "x.urdf"}})


def test_parsing_a_urdf_is_quiet_and_leaves_other_threads_output_alone(tmp_path, capfd):
    """The parser's complaints about tags it does not know are dropped at their hook, not by redirecting stdout:
    a redirect is process-wide, and it swallowed the app's "showing" line while a warm-up thread parsed."""
    import threading
    import time

    from gpd_viz.robot import _read_tree

    text = other_arm(XARM6).read_text().replace("<robot ", '<robot extra="1" ', 1)
    urdf = tmp_path / "xarm6_with_an_unknown_attribute.urdf"
    urdf.write_text(text.replace('filename="', f'filename="{other_arm(XARM6).parent}/'))
    printed = threading.Event()

    def parse() -> None:
        while not printed.is_set():
            _read_tree.cache_clear()
            _read_tree(str(urdf))

    parser = threading.Thread(target=parse)
    parser.start()
    try:
        for k in range(200):  # over about a second: many parses
            print(f"line {k}", flush=True)
            time.sleep(0.005)
    finally:
        printed.set()
        parser.join()
    out, err = capfd.readouterr()
    assert out.splitlines() == [f"line {k}" for k in range(200)] and err == ""
