"""Kinematics of the Aubo i5: the URDF joint table with its analytic forward kinematics, and MuJoCo-model FK and IK."""

from __future__ import annotations

import mujoco
import numpy as np

#: The six arm joints, base to tool, as named in ``aubo_description/urdf/aubo_i5.urdf``.
JOINT_NAMES: tuple[str, ...] = ("shoulder", "upperArm", "foreArm", "wrist1", "wrist2", "wrist3")

#: Joint origins of the URDF: (xyz in the parent link frame in m, rpy in rad). Every joint turns about its local z.
URDF_JOINT_ORIGINS: tuple[tuple[tuple[float, float, float], tuple[float, float, float]], ...] = (
    ((0.0, 0.0, 0.122), (0.0, 0.0, np.pi)),
    ((0.0, 0.1215, 0.0), (-np.pi / 2, -np.pi / 2, 0.0)),
    ((0.408, 0.0, 0.0), (-np.pi, 0.0, 0.0)),
    ((0.376, 0.0, 0.0), (np.pi, 0.0, np.pi / 2)),
    ((0.0, 0.1025, 0.0), (-np.pi / 2, 0.0, 0.0)),
    ((0.0, -0.094, 0.0), (np.pi / 2, 0.0, 0.0)),
)

#: Link masses of the URDF in kg: base, shoulder, upperArm, foreArm, wrist1, wrist2, wrist3 (sum about 9.88 kg).
URDF_LINK_MASSES: tuple[float, ...] = (0.83419, 1.57658, 4.04176, 2.27146, 0.50048, 0.50048, 0.15831)


def rpy_to_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """
    Rotation matrix of URDF roll-pitch-yaw angles (fixed axes x, then y, then z: ``R = Rz(yaw) Ry(pitch) Rx(roll)``).

    :param roll: rotation about x in rad
    :param pitch: rotation about y in rad
    :param yaw: rotation about z in rad
    :return: the 3x3 rotation matrix
    """
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return rz @ ry @ rx


def forward_kinematics(joint_angles: np.ndarray) -> list[np.ndarray]:
    """
    World poses of the six joint frames (the frames of the links they move) for the base at the world origin.

    :param joint_angles: the six joint angles in rad, base to tool
    :return: six 4x4 homogeneous transforms, one per joint frame
    """
    joint_angles = np.asarray(joint_angles, dtype=np.float64)
    if joint_angles.shape != (len(JOINT_NAMES),):
        raise ValueError(f"joint_angles has shape {joint_angles.shape}; pass one angle per joint, shape (6,)")
    pose = np.eye(4)
    poses = []
    for (xyz, rpy), angle in zip(URDF_JOINT_ORIGINS, joint_angles):
        origin = np.eye(4)
        origin[:3, :3] = rpy_to_matrix(*rpy)
        origin[:3, 3] = xyz
        turn = np.eye(4)
        turn[:3, :3] = rpy_to_matrix(0.0, 0.0, angle)
        pose = pose @ origin @ turn
        poses.append(pose)
    return poses


class ArmKinematics:
    """
    Kinematic queries on a MuJoCo model of the arm, on a private ``MjData`` so they never disturb a running simulation.

    :param model: compiled model that contains the six Aubo i5 joints and the ``tool_tip`` site
    :param site: the end-effector site that poses and inverse kinematics refer to
    """

    def __init__(self, *, model: mujoco.MjModel, site: str = "tool_tip") -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self._site_id = model.site(site).id
        self._qpos_ids = np.array([model.jnt_qposadr[model.joint(name).id] for name in JOINT_NAMES])
        self._dof_ids = np.array([model.jnt_dofadr[model.joint(name).id] for name in JOINT_NAMES])
        arm_bodies = {model.body(f"{name}_Link").id for name in JOINT_NAMES}
        # The base stands on the floor by design; every moving link must stay clear of it.
        self._moving_geoms = np.array([g for g in range(model.ngeom) if model.geom_bodyid[g] in arm_bodies])
        self._jac_pos = np.zeros((3, model.nv))
        self._jac_rot = np.zeros((3, model.nv))

    def _set(self, joint_angles: np.ndarray) -> None:
        self.data.qpos[self._qpos_ids] = joint_angles
        mujoco.mj_kinematics(self.model, self.data)

    def site_pose(self, joint_angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """
        :param joint_angles: the six joint angles in rad
        :return: world position (3,) and rotation matrix (3, 3) of the end-effector site
        """
        self._set(joint_angles)
        return self.data.site_xpos[self._site_id].copy(), self.data.site_xmat[self._site_id].reshape(3, 3).copy()

    def lowest_point(self, joint_angles: np.ndarray) -> float:
        """
        Height of the lowest surface point of the moving links (capsules and cylinders, exactly).

        :param joint_angles: the six joint angles in rad
        :return: the height in m; below zero means a link is in the floor
        """
        self._set(joint_angles)
        geoms = self._moving_geoms
        centre_z = self.data.geom_xpos[geoms, 2]
        axis_z = np.abs(self.data.geom_xmat[geoms, 8])  # z component of each geom's own z axis
        radius, half_length = self.model.geom_size[geoms, 0], self.model.geom_size[geoms, 1]
        is_capsule = self.model.geom_type[geoms] == mujoco.mjtGeom.mjGEOM_CAPSULE
        # A capsule's lowest point is its end sphere's; a cylinder's is the rim of its lower disc.
        reach_down = np.where(is_capsule, radius, radius * np.sqrt(np.clip(1.0 - axis_z**2, 0.0, 1.0)))
        return float(np.min(centre_z - axis_z * half_length - reach_down))

    def solve_ik(
        self,
        joint_angles: np.ndarray,
        target_position: np.ndarray,
        target_rotation: np.ndarray,
        *,
        iterations: int = 10,
        damping: float = 0.05,
        rotation_weight: float = 0.3,
        max_step: float = 0.2,
    ) -> np.ndarray:
        """
        Damped-least-squares inverse kinematics of the end-effector site on all six joints.

        :param joint_angles: start of the search, the six joint angles in rad
        :param target_position: wanted site position (3,) in m
        :param target_rotation: wanted site rotation matrix (3, 3)
        :param iterations: Gauss-Newton iterations
        :param damping: the damping of the least-squares step (keeps it bounded near singularities)
        :param rotation_weight: metres of position error that one radian of orientation error is worth
        :param max_step: largest joint change per iteration in rad
        :return: the joint angles found (within the joint limits), shape (6,)
        """
        q = np.array(joint_angles, dtype=np.float64)
        low, high = self.model.jnt_range[[self.model.joint(name).id for name in JOINT_NAMES]].T
        rotation_error = np.zeros(3)
        site_quat, target_quat, error_quat = np.zeros(4), np.zeros(4), np.zeros(4)
        mujoco.mju_mat2Quat(target_quat, np.ascontiguousarray(target_rotation).ravel())
        for _ in range(iterations):
            self._set(q)
            mujoco.mj_comPos(self.model, self.data)  # the Jacobian needs the dof frames that mj_comPos computes
            mujoco.mj_jacSite(self.model, self.data, self._jac_pos, self._jac_rot, self._site_id)
            mujoco.mju_mat2Quat(site_quat, self.data.site_xmat[self._site_id])
            mujoco.mju_negQuat(error_quat, site_quat)
            mujoco.mju_mulQuat(error_quat, target_quat, error_quat)
            mujoco.mju_quat2Vel(rotation_error, error_quat, 1.0)
            error = np.concatenate([target_position - self.data.site_xpos[self._site_id], rotation_weight * rotation_error])
            jac = np.vstack([self._jac_pos[:, self._dof_ids], rotation_weight * self._jac_rot[:, self._dof_ids]])
            step = jac.T @ np.linalg.solve(jac @ jac.T + damping**2 * np.eye(6), error)
            q = np.clip(q + np.clip(step, -max_step, max_step), low, high)
        return q
