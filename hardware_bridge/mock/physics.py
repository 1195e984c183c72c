"""The mock robot's physics: PlanePlant in both planes, joint friction, the 8 cell forces."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

from biped_common.joints import CELL_NAMES, JOINT_NAMES, PLANE_SIGN
from biped_common.model import (
    Contact,
    PlaneParams,
    PlanePlant,
    PlaneState,
    stationary_angle_rad,
)
from hardware_bridge.mock.errors import MockConfigError
from hardware_bridge.mock.params import JointParams, MotorParams, RobotParams

#: Largest initial plane angle, rad (as robot.initial_*_theta_rad accepts).
MAX_INITIAL_THETA_RAD = 0.6

_J = {name: i for i, name in enumerate(JOINT_NAMES)}
#: Joint indices (JOINT_NAMES order) of each plane's two ankle joints.
PLANE_JOINTS: dict[str, tuple[int, int]] = {
    'sagittal': (_J['left_ankle_pitch'], _J['right_ankle_pitch']),
    'frontal': (_J['left_ankle_roll'], _J['right_ankle_roll']),
}


def theta_omega(plant: PlanePlant) -> tuple[float, float]:
    """(theta, dtheta) of a plant without building a PlaneState.

    `PlanePlant.state` builds a frozen PlaneState; the plant's public `theta_rad` and
    `dtheta_radps` read its raw state instead (an object without them falls back to
    `.state`). The step reads the mock's own plants' properties directly (they are
    always PlanePlants).
    """
    try:
        return plant.theta_rad, plant.dtheta_radps
    except AttributeError:
        s = plant.state
        return s.theta_rad, s.dtheta_radps


class LiftOffDistribution:
    """Spread a load with a given centre over a row of contact points, never pulling.

    The weights are those of a rigid plate on equal springs: linear in position over the
    points in contact, with the points where that linear law would go negative lifted off.
    They are non-negative, sum to 1, put the load's centre exactly at `cop`, and are
    continuous in `cop`; at an extreme point all the load sits on that point.

    Args:
        positions_m: the points, strictly increasing, at least two.
    """

    def __init__(self, positions_m: Sequence[float]) -> None:
        p = [float(v) for v in positions_m]
        if len(p) < 2 or any(b <= a for a, b in itertools.pairwise(p)):
            msg = f'positions must be at least two increasing values, got {positions_m!r}'
            raise ValueError(msg)
        self.positions_m = tuple(p)
        n = len(p)
        self._mean = sum(p) / n
        # Contact windows tried in order, widest first: for a load right of the mean the
        # leftmost points lift first (windows [lo, n)), left of it the rightmost ([0, hi)).
        self._right = [self._window(p, lo, n) for lo in range(n - 1)]
        self._left = [self._window(p, 0, hi) for hi in range(n, 1, -1)]

    @staticmethod
    def _window(p: list[float], lo: int, hi: int) -> tuple[list[float], list[float]]:
        """Affine weights a + b cop of the linear law over points lo..hi-1 (others 0)."""
        n = len(p)
        active = p[lo:hi]
        m = len(active)
        mean = sum(active) / m
        spread = sum((x - mean) ** 2 for x in active)
        a = [0.0] * n
        b = [0.0] * n
        for j in range(lo, hi):
            b[j] = (p[j] - mean) / spread  # w_j = 1/m + (cop - mean)(p_j - mean)/spread
            a[j] = 1.0 / m - mean * b[j]
        return a, b

    def weights(self, cop_m: float) -> list[float]:
        """Return the weight of each point (sum 1) for a load centred at `cop_m` (clipped)."""
        p = self.positions_m
        if cop_m <= p[0] or cop_m >= p[-1]:
            out = [0.0] * len(p)
            out[0 if cop_m <= p[0] else -1] = 1.0
            return out
        windows = self._right if cop_m >= self._mean else self._left
        for a, b in windows:
            w = [ai + bi * cop_m for ai, bi in zip(a, b, strict=True)]
            low = min(w)
            if low > 0.0:                         # all points in contact: nothing to clip
                return w
            if low >= -1e-12:
                return [x if x > 0.0 else 0.0 for x in w]
        a, b = windows[-1]  # two points around cop: always non-negative, kept for safety
        return [ai + bi * cop_m for ai, bi in zip(a, b, strict=True)]


@dataclass(frozen=True)
class PlaneReport:
    """One plane's state after a step.

    Attributes:
        theta_rad: paper theta (ankle angle, body relative to the support), rad.
        dtheta_radps: its rate, rad/s.
        foot_angle_rad: support rotation about its pivot edge, rad (0 while flat).
        contact: contact state.
        heel_n: reaction at the plane's heel edge (sagittal: rear cells; frontal: right
            foot's right cells), N.
        toe_n: reaction at the toe edge (front cells; left foot's left cells), N.
    """

    theta_rad: float
    dtheta_radps: float
    foot_angle_rad: float
    contact: Contact
    heel_n: float
    toe_n: float


class RobotPhysics:
    """Both planes of the robot, the joints' friction, and the cell forces.

    Sagittal plane: one PlanePlant whose torque is the sum of the two ankle pitch joint
    torques (contact edges at the front and rear cell rows, x = +/-cell_x). Frontal plane:
    one PlanePlant for ankle roll with both feet down, contact edges at the outer cell
    columns, y = +/-(sole_y + cell_y). Leg swing and lateral sway are held rigid at 0.

    The 8 cell forces: total Fz = N_sag * N_front / ((M + m) g - push_z), exact when the
    ground is tilted in one plane only; the load is spread separably over the 2 cell rows
    (x: the lever rule, front share = F_T / N_sag) and the 4 cell columns (y:
    `LiftOffDistribution`), so that the total, the CoP x of the sagittal plant and the CoP
    y of the frontal plant are reproduced exactly.

    Ground motion: the plant sees the slope through eq. (21); when the ground's angular
    rate changes (a piecewise-linear breakpoint), the absolute angular velocity of the
    free bodies is kept: the body's (d theta -= change) while the foot is flat, the foot's
    (d foot -= change) while it pivots. The ankle's translation with the ground is ignored.

    Args:
        robot: mechanics.
        motors: rotor inertia (added as ratio^2 J per ankle joint) and friction smoothing.
        joints: per-joint ratio and friction.
    """

    def __init__(self, robot: RobotParams, motors: MotorParams, joints: dict[str, JointParams]):
        self.robot = robot
        self._joints = [joints[name] for name in JOINT_NAMES]
        self._smooth = motors.coulomb_smoothing_radps
        self._inv_smooth = 1.0 / motors.coulomb_smoothing_radps
        self._friction_coeffs = [(p.viscous_nms_per_rad, p.coulomb_nm) for p in self._joints]
        self._sag_joints = PLANE_JOINTS['sagittal']
        self._front_joints = PLANE_JOINTS['frontal']
        ankles = (*self._sag_joints, *self._front_joints)
        self._rigid = tuple(j for j in range(len(JOINT_NAMES)) if j not in ankles)
        self._sign_s = PLANE_SIGN['sagittal']
        self._sign_f = PLANE_SIGN['frontal']
        j_rotor = motors.rotor_inertia_kgm2
        half = {'sagittal': robot.cell_x_m, 'frontal': robot.sole_y_m + robot.cell_y_m}
        inertia = {'sagittal': robot.body_inertia_sagittal_kgm2,
                   'frontal': robot.body_inertia_frontal_kgm2}
        initial = {'sagittal': robot.initial_sagittal_theta_rad,
                   'frontal': robot.initial_frontal_theta_rad}
        self.planes: dict[str, PlanePlant] = {}
        self.plane_params: dict[str, PlaneParams] = {}
        for plane in ('sagittal', 'frontal'):
            left, right = PLANE_JOINTS[plane]
            reflected = j_rotor * (self._joints[left].gear_ratio ** 2
                                   + self._joints[right].gear_ratio ** 2)
            params = PlaneParams(
                body_mass_kg=robot.body_mass_kg,
                com_distance_m=robot.com_height_m,
                body_inertia_kgm2=inertia[plane] + reflected,
                foot_mass_kg=robot.foot_mass_kg,
                foot_half_length_m=half[plane],
                ankle_height_m=robot.ankle_height_m,
                gravity_mps2=robot.gravity_mps2,
                foot_com_height_m=robot.foot_com_height_m,
            )
            self.plane_params[plane] = params
            self.planes[plane] = PlanePlant(params, PlaneState(initial[plane], 0.0))
        self._sag = self.planes['sagittal']
        self._front = self.planes['frontal']
        self._half_y = half['frontal']
        self._weight_n = robot.total_mass_kg * robot.gravity_mps2
        cx, cy, sy = robot.cell_x_m, robot.cell_y_m, robot.sole_y_m
        self._y_split = LiftOffDistribution([-sy - cy, -sy + cy, sy - cy, sy + cy])
        # Cell -> (row index in [rear, front], column index in [-y ... +y]) and position.
        self._cell_rc: list[tuple[int, int]] = []
        #: Cell positions in base_footprint (x, y), CELL_NAMES order, m.
        self.cell_positions_m: tuple[tuple[float, float], ...]
        positions = []
        for name in CELL_NAMES:
            foot, fr, lr = name.split('_')
            row = 1 if fr == 'front' else 0
            base = sy if foot == 'left' else -sy
            y = base + (cy if lr == 'left' else -cy)
            col = [-sy - cy, -sy + cy, sy - cy, sy + cy].index(y)
            self._cell_rc.append((row, col))
            positions.append((cx if row else -cx, y))
        self.cell_positions_m = tuple(positions)
        self._rates = {'sagittal': 0.0, 'frontal': 0.0}
        self._sag_forces = (0.0, 0.0)
        self._front_forces = (0.0, 0.0)
        #: Net torque on each joint in the last step (motor minus friction), N m.
        self.joint_torque_nm: list[float] = [0.0] * len(JOINT_NAMES)
        #: Friction torque at each joint in the last step (opposing motion), N m.
        self.friction_nm: list[float] = [0.0] * len(JOINT_NAMES)
        self.cell_forces_n: list[float] = [0.0] * len(CELL_NAMES)
        self._last_push_z = 0.0
        self.settle()

    # -- helpers -------------------------------------------------------------------------

    def friction_torque_nm(self, joint: int, velocity_radps: float) -> float:
        """Friction at a joint for a joint velocity (opposes it), N m."""
        p = self._joints[joint]
        return (p.viscous_nms_per_rad * velocity_radps
                + p.coulomb_nm * math.tanh(velocity_radps / self._smooth))

    def joint_angles_rad(self) -> list[float]:
        """True joint angles (JOINT_NAMES order), rad."""
        qs = self._sign_s * self._sag.theta_rad
        qf = self._sign_f * self._front.theta_rad
        return [qf, qf, qs, qs, 0.0, 0.0]

    def joint_velocities_radps(self) -> list[float]:
        """True joint velocities (JOINT_NAMES order), rad/s."""
        ws = self._sign_s * self._sag.dtheta_radps
        wf = self._sign_f * self._front.dtheta_radps
        return [wf, wf, ws, ws, 0.0, 0.0]

    def report(self, plane: str) -> PlaneReport:
        """The plane's state and reactions after the last step."""
        state = self.planes[plane].state
        heel, toe = self._sag_forces if plane == 'sagittal' else self._front_forces
        return PlaneReport(state.theta_rad, state.dtheta_radps, state.foot_angle_rad,
                           state.contact, heel, toe)

    def start_balanced(self, ground_pitch_rad: float, ground_roll_rad: float,
                       push: tuple[float, float, float]) -> None:
        """Put both planes at rest in the posture the balance law settles to (CoP centred).

        Raises:
            MockConfigError: no such posture (the load cannot be balanced).
        """
        loads = {'sagittal': (ground_pitch_rad, push[0]), 'frontal': (-ground_roll_rad, push[1])}
        for plane, (alpha, push_n) in loads.items():
            try:
                theta = stationary_angle_rad(self.plane_params[plane], alpha, push_n, push[2])
            except ValueError as exc:
                msg = f'robot.start_balanced: {plane} plane: {exc}'
                raise MockConfigError(msg) from None
            if abs(theta) > MAX_INITIAL_THETA_RAD:
                msg = (f'robot.start_balanced: {plane} plane: the balanced posture {theta:.3f} '
                       f'rad is beyond +/-{MAX_INITIAL_THETA_RAD} rad')
                raise MockConfigError(msg)
            self.planes[plane].reset(PlaneState(theta, 0.0))

    def settle(self, ground_pitch_rad: float = 0.0, ground_roll_rad: float = 0.0,
               push: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        """Compute the reactions and cell forces of the current state with zero torque."""
        alpha_s, alpha_f = ground_pitch_rad, -ground_roll_rad
        fs = self._sag.forces(0.0, alpha_s, push[0], push[2])
        ff = self._front.forces(0.0, alpha_f, push[1], push[2])
        self._sag_forces = (fs.heel_n, fs.toe_n)
        self._front_forces = (ff.heel_n, ff.toe_n)
        self._last_push_z = push[2]
        self._distribute()

    # -- the step ------------------------------------------------------------------------

    def step(
        self,
        motor_torque_nm: Sequence[float],
        dt_s: float,
        ground_pitch_rad: float,
        ground_roll_rad: float,
        ground_pitch_rate_radps: float,
        ground_roll_rate_radps: float,
        push_x_n: float,
        push_y_n: float,
        push_z_n: float,
    ) -> None:
        """Advance both planes by `dt_s` with the joints' motor torques held.

        Args:
            motor_torque_nm: torque of each joint's drive (JOINT_NAMES order), N m.
            dt_s: step, s.
            ground_pitch_rad: ground pitch (REP-103, + = toe down), rad.
            ground_roll_rad: ground roll (REP-103, + = left side up), rad.
            ground_pitch_rate_radps: its rate over this step, rad/s.
            ground_roll_rate_radps: its rate over this step, rad/s.
            push_x_n: push on the body CoM along base x, N.
            push_y_n: along base y, N.
            push_z_n: along base z (up), N.
        """
        # Plane slope alpha (eq. 21, + tips toward the plane's toe edge): sagittal toe = +x,
        # pitch + = toe down; frontal toe = +y (left), roll + = left up.
        rates = self._rates
        if ground_pitch_rate_radps != rates['sagittal']:
            self._ground_rate('sagittal', self._sag, ground_pitch_rate_radps)
        if -ground_roll_rate_radps != rates['frontal']:
            self._ground_rate('frontal', self._front, -ground_roll_rate_radps)
        torque = self.joint_torque_nm
        friction = self.friction_nm
        inv = self._inv_smooth
        tanh = math.tanh
        coeffs = self._friction_coeffs
        for j in self._rigid:                     # held joints: no motion, no friction
            torque[j] = motor_torque_nm[j]
        # Both ankles of a plane move together (velocity v = sign * the plant's rate).
        def plane_torque(joints: tuple[int, ...], sign: float, rate_radps: float) -> float:
            v = sign * rate_radps
            total = 0.0
            for j in joints:
                b, c = coeffs[j]
                f = b * v + c * tanh(v * inv) if v != 0.0 else 0.0
                friction[j] = f
                t = motor_torque_nm[j] - f
                torque[j] = t
                total += t
            return sign * total

        tau_s = plane_torque(self._sag_joints, self._sign_s, self._sag.dtheta_radps)
        tau_f = plane_torque(self._front_joints, self._sign_f, self._front.dtheta_radps)
        fs = self._sag.step_reactions(tau_s, dt_s, ground_pitch_rad, push_x_n, push_z_n)
        ff = self._front.step_reactions(tau_f, dt_s, -ground_roll_rad, push_y_n, push_z_n)
        self._sag_forces = (fs[0], fs[1])
        self._front_forces = (ff[0], ff[1])
        self._last_push_z = push_z_n
        self._distribute()

    def _ground_rate(self, plane: str, plant: PlanePlant, rate: float) -> None:
        change = rate - self._rates[plane]
        if change == 0.0:
            return
        self._rates[plane] = rate
        s = plant.state
        if s.contact == Contact.FALLEN:
            return
        if s.contact == Contact.FLAT:
            plant.reset(PlaneState(s.theta_rad, s.dtheta_radps - change, 0.0, 0.0, s.contact))
        else:
            plant.reset(PlaneState(s.theta_rad, s.dtheta_radps, s.foot_angle_rad,
                                   s.dfoot_angle_radps - change, s.contact))

    def _distribute(self) -> None:
        hs, ts = self._sag_forces
        hf, tf = self._front_forces
        n_s = hs + ts
        n_f = hf + tf
        ref = self._weight_n - self._last_push_z
        forces = self.cell_forces_n
        if n_s <= 0.0 or n_f <= 0.0 or ref <= 0.0:
            for i in range(len(forces)):
                forces[i] = 0.0
            return
        total = n_s * n_f / ref
        front = ts / n_s                          # two rows: the lever rule, = wx[1]
        wx = (total * (1.0 - front), total * front)
        wy = self._y_split.weights(self._half_y * (tf - hf) / n_f)
        forces[:] = [wx[row] * wy[col] for row, col in self._cell_rc]  # same list object
