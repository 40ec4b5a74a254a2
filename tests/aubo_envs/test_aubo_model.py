"""The Aubo i5 MJCF against the URDF table: kinematics, masses, servo tracking, floor checks and IK."""

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from aubo_envs.kinematics import JOINT_NAMES, URDF_LINK_MASSES, ArmKinematics, forward_kinematics  # noqa: E402
from aubo_envs.robot import AUBO_I5_MAX_VELOCITY, JointBackend, MujocoBackend, load_model  # noqa: E402

#: aubo_description's aubo_i5.urdf: forward kinematics at zero angles puts wrist3 at about (0, -0.2155, 1.0085) m.
WRIST3_AT_ZERO = np.array([0.0, -0.2155, 1.0085])


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return load_model("aubo_i5.xml")


def body_pose(model: mujoco.MjModel, joint_angles: np.ndarray, body: str) -> tuple[np.ndarray, np.ndarray]:
    data = mujoco.MjData(model)
    data.qpos[:6] = joint_angles
    mujoco.mj_kinematics(model, data)
    return data.xpos[model.body(body).id].copy(), data.xmat[model.body(body).id].reshape(3, 3).copy()


def test_zero_pose_matches_the_spec_figure(model):
    mjcf_wrist3, _ = body_pose(model, np.zeros(6), "wrist3_Link")
    urdf_wrist3 = forward_kinematics(np.zeros(6))[-1][:3, 3]
    np.testing.assert_allclose(mjcf_wrist3, WRIST3_AT_ZERO, atol=1e-4)
    np.testing.assert_allclose(urdf_wrist3, WRIST3_AT_ZERO, atol=1e-4)


def test_mjcf_frames_equal_the_urdf_chain_at_random_angles(model):
    rng = np.random.default_rng(0)
    for _ in range(20):
        angles = rng.uniform(-3.0, 3.0, size=6)
        urdf_poses = forward_kinematics(angles)
        for name, urdf_pose in zip(JOINT_NAMES, urdf_poses):
            position, rotation = body_pose(model, angles, f"{name}_Link")
            np.testing.assert_allclose(position, urdf_pose[:3, 3], atol=1e-6)
            np.testing.assert_allclose(rotation, urdf_pose[:3, :3], atol=1e-6)


def test_joints_limits_masses_and_actuators(model):
    assert model.nq == 6 and model.nu == 6
    for name in JOINT_NAMES:
        joint = model.joint(name)
        np.testing.assert_allclose(joint.range, [-3.04, 3.04])
        assert model.actuator(name).trnid[0] == joint.id
        assert model.actuator(name).biastype == mujoco.mjtBias.mjBIAS_AFFINE  # a position servo
    np.testing.assert_allclose(model.body_mass[1:], URDF_LINK_MASSES, rtol=1e-4)
    assert model.body_mass.sum() == pytest.approx(9.88, abs=0.05)
    # The light wrists need armature to stay stable under stiff servos.
    for name in ("wrist1", "wrist2", "wrist3"):
        assert model.dof_armature[model.joint(name).dofadr[0]] >= 0.05


def test_load_model_rejects_unknown_assets():
    with pytest.raises(ValueError, match="not a file in aubo_envs/assets"):
        load_model("no_such_scene.xml")


def test_load_model_does_not_depend_on_the_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert load_model("door_scene.xml").njnt == 7


def test_backend_is_a_joint_backend_and_tracks_a_target(model):
    backend = MujocoBackend(model=model, joint_names=JOINT_NAMES, frame_skip=25)
    assert isinstance(backend, JointBackend)
    backend.reset(np.zeros(6))
    target = np.array([-0.503, 0.605, -1.676, 1.391, 0.4, -0.4])
    for _ in range(30):
        state = backend.command(target)
    np.testing.assert_allclose(state.positions, target, atol=5e-3)
    assert np.abs(state.velocities).max() < 0.05


def test_backend_moves_on_a_straight_joint_line_within_the_velocity_limits(model):
    backend = MujocoBackend(model=model, joint_names=JOINT_NAMES, frame_skip=25)
    backend.reset(np.zeros(6))
    limits = np.array([AUBO_I5_MAX_VELOCITY[name] for name in JOINT_NAMES])
    target = np.array([1.5, -0.6, 1.2, 1.5, 1.5, -1.5])  # clear of the floor all the way
    peak = np.zeros(6)
    for step in range(20):
        state = backend.command(target)
        peak = np.maximum(peak, np.abs(state.velocities))
        if step == 4:  # mid-way, every joint has covered about the same fraction of its way (big joints lag a little)
            fractions = state.positions / target
            assert np.ptp(fractions) < 0.1 and 0.2 < fractions.mean() < 0.9
    np.testing.assert_allclose(state.positions, target, atol=5e-3)
    # The servos overshoot their ramping set-points only a little; the slowest joint (wrists, 2.6 rad/s) sets the pace.
    assert np.all(peak < 1.1 * limits)
    assert peak[3] > 0.9 * limits[3]


def test_backend_holds_still_without_sagging(model):
    backend = MujocoBackend(model=model, joint_names=JOINT_NAMES, frame_skip=25)
    pose = np.array([0.3, 1.2, -0.6, 0.5, 0.0, 0.0])  # upper arm tilted far, loaded by gravity
    backend.reset(pose)
    for _ in range(40):
        state = backend.command(pose)
    np.testing.assert_allclose(state.positions, pose, atol=2e-3)


def test_backend_rejects_a_bad_frame_skip(model):
    with pytest.raises(ValueError, match="frame_skip=0"):
        MujocoBackend(model=model, joint_names=JOINT_NAMES, frame_skip=0)


def test_lowest_point_agrees_with_mujoco_floor_contacts(model):
    kinematics = ArmKinematics(model=model)
    data = mujoco.MjData(model)
    floor = model.geom("floor").id
    rng = np.random.default_rng(1)
    checked_below = checked_above = 0
    for _ in range(300):
        angles = np.concatenate([rng.uniform(-1.7, 1.7, size=4), np.zeros(2)])
        lowest = kinematics.lowest_point(angles)
        if abs(lowest) < 5e-3:
            continue  # grazing: contact margins decide, not geometry
        data.qpos[:] = angles
        mujoco.mj_forward(model, data)
        touches_floor = any(floor in (c.geom1, c.geom2) for c in data.contact[: data.ncon])
        assert touches_floor == (lowest < 0), angles
        checked_below += lowest < 0
        checked_above += lowest > 0
    assert checked_below > 20 and checked_above > 20


def test_ik_reaches_a_pose(model):
    kinematics = ArmKinematics(model=model)
    target_rotation = np.column_stack([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    target_position = np.array([0.4, -0.2, 0.5])
    start = np.array([1.5, -0.3, -1.8, 1.7, -0.1, 1.6])
    solution = kinematics.solve_ik(start, target_position, target_rotation, iterations=50)
    position, rotation = kinematics.site_pose(solution)
    np.testing.assert_allclose(position, target_position, atol=1e-4)
    np.testing.assert_allclose(rotation, target_rotation, atol=1e-3)


def test_forward_kinematics_rejects_a_wrong_shape():
    with pytest.raises(ValueError, match="shape \\(6,\\)"):
        forward_kinematics(np.zeros(4))
