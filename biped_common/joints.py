"""Joint names and how the paper's planar quantities map onto the robot's joints and cells."""

from __future__ import annotations

from typing import Final

#: The six joints, in the order of the paper's Fig. 10 (1)-(6).
JOINT_NAMES: Final[tuple[str, ...]] = (
    'left_ankle_roll',
    'right_ankle_roll',
    'left_ankle_pitch',
    'right_ankle_pitch',
    'leg_swing',
    'lateral_sway',
)

#: Joints that carry the sagittal-plane law (the paper's theta, tau): ankle pitch.
SAGITTAL_JOINTS: Final[tuple[str, str]] = ('left_ankle_pitch', 'right_ankle_pitch')

#: Joints that carry the frontal-plane law: ankle roll.
FRONTAL_JOINTS: Final[tuple[str, str]] = ('left_ankle_roll', 'right_ankle_roll')

#: The eight load cells: foot (left/right) and corner in the sole frame
#: (front = +x = toe side, rear = -x = heel side, left = +y, right = -y).
CELL_NAMES: Final[tuple[str, ...]] = (
    'left_front_left',
    'left_front_right',
    'left_rear_left',
    'left_rear_right',
    'right_front_left',
    'right_front_right',
    'right_rear_left',
    'right_rear_right',
)

#: Sign of each plane's paper angle theta relative to the joint angle (REP-103 joints).
#:
#: Sagittal: ankle pitch is the rotation of the leg about the sole's +y axis, so a
#: positive pitch tips the body forward, towards the toe: theta = +q_pitch,
#: tau = +effort (torque on the leg), F_T = front (toe) cells, F_H = rear (heel) cells,
#: CoP x = +P_CoP (positive forward).
#:
#: Frontal: the plane's "forward" axis is +y (left), so the paper's toe edge is the
#: left edge of the support and the heel edge the right one. Ankle roll is a rotation
#: about +x, which tips the body towards -y: theta = -q_roll, tau = -effort,
#: CoP y = +P_CoP.
PLANE_SIGN: Final[dict[str, float]] = {'sagittal': 1.0, 'frontal': -1.0}


def plane_angle_rad(plane: str, left_joint_rad: float, right_joint_rad: float) -> float:
    """Return the paper's theta for a plane from its two ankle joint angles.

    Args:
        plane: 'sagittal' (ankle pitch) or 'frontal' (ankle roll).
        left_joint_rad: left ankle joint angle of that plane, rad.
        right_joint_rad: right ankle joint angle of that plane, rad.

    Returns:
        The plane's body lean theta, rad (mean of both ankles, paper sign).
    """
    return PLANE_SIGN[plane] * 0.5 * (left_joint_rad + right_joint_rad)


def joint_torques_nm(plane: str, plane_torque_nm: float) -> tuple[float, float]:
    """Split a plane's torque tau (paper sign) equally over its two ankle joints.

    Args:
        plane: 'sagittal' or 'frontal'.
        plane_torque_nm: the law's tau for the whole robot in that plane, N·m.

    Returns:
        (left, right) joint efforts in the REP-103 joint sign, N·m.
    """
    effort = PLANE_SIGN[plane] * 0.5 * plane_torque_nm
    return effort, effort


def plane_torque_nm(plane: str, left_effort_nm: float, right_effort_nm: float) -> float:
    """Return the paper's tau for a plane from its two ankle joint efforts (inverse split)."""
    return PLANE_SIGN[plane] * (left_effort_nm + right_effort_nm)
