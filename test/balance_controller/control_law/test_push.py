"""The push observer on a simulated pendulum: a sudden push fed forward, normal motion not."""

from __future__ import annotations

import math

import pytest

from balance_controller.control_law.push import (
    DEFAULT_CELL_BANDWIDTH_RADPS,
    DEFAULT_DEADBAND_RADPS2,
    DEFAULT_GAIN,
    MAX_CELL_BANDWIDTH_RADPS,
    PUSH_OBSERVER_MODES,
    PushObserver,
    dead_zone,
)
from biped_common.model import PlaneParams

#: The mock's sagittal plane as the controller models it (I with the rotors' share).
PARAMS = PlaneParams(body_mass_kg=3.62, com_distance_m=0.15, body_inertia_kgm2=0.0987,
                     foot_mass_kg=0.5, foot_half_length_m=0.07, ankle_height_m=0.065)
VISCOUS = 0.3
COULOMB = 0.06
DT = 1e-3
#: The bridge's velocity filter: 50 Hz first order on the backward difference.
FILTER_A = math.exp(-2.0 * math.pi * 50.0 * DT)
QUANTUM = 2.0 * math.pi / 2000.0 / 28.0
BAND = DEFAULT_DEADBAND_RADPS2 * PARAMS.body_inertia_kgm2


def _plant_cycle(phi: float, rate: float, alpha: float, applied_nm: float, t: float,
                 push_nm, ground_rate) -> tuple[float, float, float]:
    """One 1 ms cycle of the body in space ending at t, in ten sub-steps.

    ``I phi'' = M g L sin(phi) + applied - friction(joint rate) + push``, the joint rate the
    body's minus the ground's (`ground_rate(t)`, None: still); returns (phi, its rate, the
    ground's angle alpha).
    """
    inertia = PARAMS.body_inertia_kgm2
    mgl = PARAMS.gravity_moment_nm
    for i in range(10):
        ts = t - DT + (i + 0.5) * DT / 10
        g_rate = ground_rate(ts) if ground_rate else 0.0
        joint = rate - g_rate
        friction = VISCOUS * joint + COULOMB * math.tanh(joint / 0.01)
        acc = (mgl * math.sin(phi) + applied_nm - friction + push_nm(ts)) / inertia
        phi += DT / 10 * (rate + 0.5 * DT / 10 * acc)
        rate += DT / 10 * acc
        alpha += DT / 10 * g_rate
    return phi, rate, alpha


def _simulate(push_nm, duration_s=1.5, kp=20.0, kd=3.0, feed_forward=False,
              ground_rate=None):
    """A body on the ankle held by a PD (plus the observer's feed-forward if asked).

    The plant: ``I phi'' = M g L sin(phi) + tau(k-2) - friction + push``, the torque
    reaching the joint two cycles after it is computed (the boards' latency), the angle
    quantized like the mock's encoder and its rate filtered like the bridge's;
    `ground_rate(t)` moves the ankle without the body (a slope's flattening). Returns the
    observer and per-cycle rows (t, push, moment estimate, feed-forward, body angle).
    """
    obs = PushObserver(PARAMS, VISCOUS, COULOMB)
    mgl = PARAMS.gravity_moment_nm
    phi = rate = alpha = 0.0
    commands = [0.0, 0.0]
    theta_prev = omega = 0.0
    rows = []
    for k in range(1, round(duration_s / DT) + 1):
        t = k * DT
        applied = commands[-2]
        phi, rate, alpha = _plant_cycle(phi, rate, alpha, applied, t, push_nm, ground_rate)
        theta = round((phi - alpha) / QUANTUM) * QUANTUM
        omega = FILTER_A * omega + (1.0 - FILTER_A) * (theta - theta_prev) / DT
        theta_prev = theta
        ff = obs.update(DT, theta, omega, applied)
        tau = -mgl * math.sin(theta) - kp * theta - kd * omega
        commands.append(tau + ff if feed_forward else tau)
        rows.append((t, push_nm(t), obs.moment_nm, ff, phi))
    return obs, rows


def _step(size_nm, at_s=0.5, rise_s=0.01):
    return lambda t: size_nm * min(1.0, max(0.0, (t - at_s) / rise_s))


def test_dead_zone_is_zero_inside_and_continuous_at_its_edges():
    assert dead_zone(0.2, 0.3) == 0.0
    assert dead_zone(-0.3, 0.3) == 0.0
    assert dead_zone(0.5, 0.3) == pytest.approx(0.2)
    assert dead_zone(-0.5, 0.3) == pytest.approx(-0.2)
    assert dead_zone(0.3 + 1e-9, 0.3) == pytest.approx(1e-9)
    assert dead_zone(0.7, 0.0) == 0.7


@pytest.mark.parametrize('size_nm', [1.5, -1.5])
def test_a_sudden_push_is_estimated_and_fed_forward(size_nm):
    _, rows = _simulate(_step(size_nm), duration_s=3.6)
    # the estimate converges on the push's moment within 0.1 s (the observer's lag)
    late = [d for t, _, d, *_ in rows if 0.6 <= t <= 0.7]
    assert all(d == pytest.approx(size_nm, abs=0.05) for d in late)
    # the feed-forward opposes it beyond the dead band, at twice the excess (less what the
    # baseline has followed meanwhile)
    peak = min(rows, key=lambda r: -abs(r[3]))
    assert math.copysign(1.0, peak[3]) == -math.copysign(1.0, size_nm)
    ideal = DEFAULT_GAIN * (abs(size_nm) - BAND)
    assert 0.8 * ideal <= abs(peak[3]) <= ideal
    # first within 30 ms of the push's start
    first = next(t for t, _, _, ff, _ in rows if ff)
    assert 0.5 < first < 0.53
    # and it fades once the push is steady (the baseline follows it over
    # engaged_washout_s), gone once the remainder is inside the band
    at = [abs(next(r[3] for r in rows if r[0] >= t - 1e-9)) for t in (0.8, 1.2, 3.5)]
    assert abs(peak[3]) > at[0] > at[1] > 0.0
    assert at[-1] == 0.0


def test_with_the_feed_forward_the_push_moves_the_body_less():
    # the same PD with and without the feed-forward: a 1.5 N·m push, 0.2 s after its start
    def body_at(ff):
        obs, rows = _simulate(_step(1.5), duration_s=0.7, feed_forward=ff)
        assert obs.fault is None
        return next(r[4] for r in rows if r[0] >= 0.7 - 1e-9)
    without, with_ff = body_at(False), body_at(True)
    assert without > 0.0
    assert with_ff < 0.6 * without


def test_no_disturbance_no_feed_forward():
    obs, rows = _simulate(lambda t: 0.0, duration_s=0.5)
    assert all(r[3] == 0.0 for r in rows)
    assert obs.fault is None


@pytest.mark.parametrize('size_nm', [0.3, -0.3])
def test_a_push_inside_the_dead_band_is_left_to_the_law(size_nm):
    assert abs(size_nm) < BAND
    _, rows = _simulate(_step(size_nm))
    assert all(r[3] == 0.0 for r in rows)


def test_a_slow_push_is_left_to_the_law():
    # 0.6 N·m ramped over 0.5 s (the push scenario's 4 N): the washout follows it
    _, rows = _simulate(lambda t: 0.6 * min(1.0, max(0.0, (t - 0.3) / 0.5)))
    assert all(r[3] == 0.0 for r in rows)


def test_no_feed_forward_while_settling_after_a_reset():
    obs = PushObserver(PARAMS, VISCOUS)
    # a state the model does not explain at once: a large moment is estimated...
    obs.update(DT, 0.0, 0.0, 0.0)
    for _ in range(40):
        assert obs.update(DT, 0.01, 0.0, 0.0) == 0.0  # ... within settle_s: no torque
    assert obs.moment_nm != 0.0


def test_hold_follows_the_given_state_without_feed_forward():
    obs, _ = _simulate(_step(1.5), duration_s=0.55)
    assert obs.feedforward_nm != 0.0
    obs.hold(0.2, 1.0)
    assert (obs.body_angle_rad, obs.body_rate_radps) == (0.2, 1.0)
    assert obs.feedforward_nm == 0.0
    assert obs.baseline_nm == obs.moment_nm
    # no feed-forward for hold_s after it, whatever the estimate does
    for k in range(round(obs.hold_s / DT) - 1):
        assert obs.update(DT, 0.2 + (k + 1) * DT, 1.0, 0.0) == 0.0
    obs.hold(math.nan, 1.0)  # ignored: the state kept
    assert math.isfinite(obs.body_angle_rad)


@pytest.mark.parametrize('bad', [
    {'dt_s': 0.0}, {'dt_s': -1e-3}, {'dt_s': 0.5}, {'dt_s': math.nan},
    {'body_angle_rad': math.nan}, {'body_angle_rad': math.inf},
    {'joint_rate_radps': -math.inf}, {'torque_nm': math.nan}, {'torque_nm': None},
    {'torque_nm': True}, {'body_angle_rad': '0.1'}, {'dt_s': 10 ** 400},
])
def test_a_bad_input_is_refused_the_estimate_held_no_feed_forward(bad):
    obs, _ = _simulate(_step(1.5), duration_s=0.55)
    before = (obs.moment_nm, obs.baseline_nm, obs.body_angle_rad, obs.body_rate_radps)
    inputs = {'dt_s': DT, 'body_angle_rad': 0.01, 'joint_rate_radps': 0.1,
              'torque_nm': -0.5, **bad}
    assert obs.update(**inputs) == 0.0
    assert obs.feedforward_nm == 0.0
    assert obs.fault is not None and 'refused' in obs.fault
    assert (obs.moment_nm, obs.baseline_nm, obs.body_angle_rad,
            obs.body_rate_radps) == before
    obs.update(DT, obs.body_angle_rad, 0.0, 0.0)
    assert obs.fault is None


@pytest.mark.parametrize(('name', 'value'), [
    ('viscous_nms_per_rad', -0.1), ('viscous_nms_per_rad', math.nan),
    ('coulomb_nm', -1.0), ('bandwidth_radps', 0.5), ('bandwidth_radps', 1000.0),
    ('bandwidth_radps', math.inf), ('washout_s', 0.0), ('engaged_washout_s', -1.0),
    ('deadband_radps2', -1.0), ('gain', 11.0), ('gain', math.nan), ('settle_s', -0.1),
    ('hold_s', 20.0), ('max_dt_s', 0.0),
])
def test_parameters_are_validated(name, value):
    kwargs = {'params': PARAMS, 'viscous_nms_per_rad': VISCOUS, name: value}
    with pytest.raises(ValueError, match=name):
        PushObserver(**kwargs)


def test_params_must_be_a_plane_model():
    with pytest.raises(ValueError, match='PlaneParams'):
        PushObserver('sagittal', VISCOUS)  # type: ignore[arg-type]


def test_the_modes():
    assert PUSH_OBSERVER_MODES == ('off', 'on')


@pytest.mark.parametrize('rate_radps', [0.11, -0.11])
def test_a_slope_flattening_is_not_taken_for_a_push(rate_radps):
    # the pilot slope's flattening: the ground turning at 0.11 rad/s for 1 s, its rate
    # starting and stopping at once (an ankle rate step the body in space does not have)
    _, rows = _simulate(lambda t: 0.0, duration_s=1.6,
                        ground_rate=lambda t: rate_radps if 0.3 <= t < 1.3 else 0.0)
    assert max(abs(r[2]) for r in rows) > 0.1  # the observer sees something
    assert all(r[3] == 0.0 for r in rows)


# -- the load cells' measurement -----------------------------------------------------------

def _cop_moment_nm(theta, omega, tau_net, alpha, force_n):
    """P F_z of the model's body on a flat, static foot (biped_common.model.dynamics)."""
    from biped_common.model.dynamics import flat_constants, flat_dynamics, model_constants
    k = flat_constants(model_constants(PARAMS))
    weight = PARAMS.body_mass_kg * PARAMS.gravity_mps2
    fx = weight * math.sin(alpha) + force_n
    fy = weight * (1.0 - math.cos(alpha))
    _, diff, _, _ = flat_dynamics(math.sin(theta), math.cos(theta), omega, tau_net, fx, fy, k)
    # l (F_H - F_T) = tau + h f_x; the CoP from the foot's centre P = -l (F_H - F_T) / F_z
    return -PARAMS.foot_half_length_m * diff


@pytest.mark.parametrize(('theta', 'omega', 'torque', 'alpha', 'force_n'), [
    (0.0, 0.0, 0.0, 0.0, 10.0), (0.05, 0.3, -1.2, 0.0, -8.0), (-0.2, -1.0, 2.0, 0.1, 4.0),
    (0.3, 0.0, 0.5, -0.25, 0.0), (0.0, 0.0, 0.0, 0.2, 0.0),
])
def test_the_cells_show_the_pushs_moment_on_the_model(theta, omega, torque, alpha, force_n):
    # the foot's moment balance and the body's equation of the plant's own model, with a
    # slope's load: what the observer reads back from P F_z is the push's moment F L cos
    obs = PushObserver(PARAMS, VISCOUS, COULOMB, cell_bandwidth_radps=100.0)
    friction = VISCOUS * omega + COULOMB * math.tanh(omega / 0.01)
    measured = _cop_moment_nm(theta, omega, torque - friction, alpha, force_n)
    moment = obs.cell_moment(theta + alpha, omega, torque, measured, theta)
    assert moment == pytest.approx(force_n * PARAMS.com_distance_m * math.cos(theta),
                                   abs=1e-9)
    assert obs.cell_moment_nm == moment
    # what a push shows at once: g d with g = h (1/L - M L / I) upright, 0.076 m/m
    g = PARAMS.ankle_height_m * (1.0 / PARAMS.com_distance_m - PARAMS.body_mass_kg
                                 * PARAMS.com_distance_m / PARAMS.body_inertia_kgm2)
    assert g == pytest.approx(0.0757, abs=1e-3)


def _simulate_cells(push_nm, bandwidth_radps, duration_s=1.0, noise_nm=0.004, seed=1,
                    ground_rate=None, **kwargs):
    """`_simulate`'s pendulum and PD (no feed-forward), the observer also given P F_z.

    The CoP moment is the model's (`_cop_moment_nm`, the push a force on the CoM) plus
    white noise of `noise_nm` (the mock's cells: about 4 mN·m on the sagittal moment).
    Returns rows (t, push, moment estimate, feed-forward).
    """
    import random
    rng = random.Random(seed)
    obs = PushObserver(PARAMS, VISCOUS, COULOMB, cell_bandwidth_radps=bandwidth_radps,
                       **kwargs)
    mgl = PARAMS.gravity_moment_nm
    length = PARAMS.com_distance_m
    phi = rate = alpha = 0.0
    commands = [0.0, 0.0]
    theta_prev = omega = 0.0
    rows = []
    for k in range(1, round(duration_s / DT) + 1):
        t = k * DT
        applied = commands[-2]
        phi, rate, alpha = _plant_cycle(phi, rate, alpha, applied, t, push_nm, ground_rate)
        joint = rate - (ground_rate(t) if ground_rate else 0.0)
        friction = VISCOUS * joint + COULOMB * math.tanh(joint / 0.01)
        true_theta = phi - alpha
        force = push_nm(t) / (length * math.cos(true_theta))
        cop_moment = (_cop_moment_nm(true_theta, joint, applied - friction, alpha, force)
                      + rng.gauss(0.0, noise_nm))
        theta = round(true_theta / QUANTUM) * QUANTUM
        omega = FILTER_A * omega + (1.0 - FILTER_A) * (theta - theta_prev) / DT
        theta_prev = theta
        ff = obs.update(DT, theta, omega, applied, cop_moment, theta)
        commands.append(-mgl * math.sin(theta) - 20.0 * theta - 3.0 * omega)
        rows.append((t, push_nm(t), obs.moment_nm, ff))
    return rows


@pytest.mark.parametrize('size_nm', [1.5, -1.5])
def test_with_the_cells_a_sudden_push_is_known_sooner(size_nm):
    # half the push's moment estimated: with the cells within 10 ms of its start (the
    # push itself rises over 10 ms), from the angle alone only after the encoders count
    def half_at(bandwidth):
        rows = _simulate_cells(_step(size_nm), bandwidth)
        return next(t for t, _, d, _ in rows if abs(d) >= 0.5 * abs(size_nm)) - 0.5
    with_cells, angle_only = half_at(DEFAULT_CELL_BANDWIDTH_RADPS), half_at(0.0)
    assert with_cells < 0.010
    assert angle_only > with_cells + 0.004
    # and it converges on the push's moment
    rows = _simulate_cells(_step(size_nm), 200.0)
    late = [d for t, _, d, _ in rows if 0.6 <= t <= 0.7]
    assert all(d == pytest.approx(size_nm, abs=0.08) for d in late)


def test_with_the_cells_no_disturbance_no_feed_forward_a_slope_flattening_little():
    rows = _simulate_cells(lambda t: 0.0, DEFAULT_CELL_BANDWIDTH_RADPS, duration_s=1.6)
    assert all(r[3] == 0.0 for r in rows)
    # a ground turning the joint at +-0.11 rad/s at once (the body's angle here the ankle's:
    # the slope's load, and the joint's friction a cycle before the encoders count, reach
    # the cells): a little gets through, a tenth of a 10 N push's feed-forward (the angle
    # path alone: none, `test_a_slope_flattening_is_not_taken_for_a_push`)
    for rate in (0.11, -0.11):
        rows = _simulate_cells(lambda t: 0.0, DEFAULT_CELL_BANDWIDTH_RADPS, duration_s=1.6,
                               ground_rate=lambda t, r=rate: r if 0.3 <= t < 1.3 else 0.0)
        assert max(abs(r[3]) for r in rows) < 0.25


def test_without_a_cell_measurement_the_angle_path_alone():
    # NaN (no CoP this cycle) or a bandwidth of 0: the observer of before, to the bit
    def run(bandwidth, cop):
        obs = PushObserver(PARAMS, VISCOUS, COULOMB, cell_bandwidth_radps=bandwidth)
        out = []
        for k in range(200):
            out.append(obs.update(DT, 1e-4 * k * k * 1e-2, 0.02, -0.1, cop(k), math.nan))
            out.append(obs.moment_nm)
        return out
    before = run(0.0, lambda k: 0.5)
    assert run(200.0, lambda k: math.nan) == before
    assert run(0.0, lambda k: math.nan) == before
    assert run(200.0, lambda k: 0.5) != before


@pytest.mark.parametrize(('name', 'value'), [
    ('cell_bandwidth_radps', -1.0), ('cell_bandwidth_radps', MAX_CELL_BANDWIDTH_RADPS + 1.0),
    ('cell_bandwidth_radps', math.nan), ('cell_bandwidth_radps', math.inf),
    ('cell_bandwidth_radps', '100'), ('cell_bandwidth_radps', True),
    ('cell_rest_radps', -0.1), ('cell_rest_radps', math.nan), ('cell_quiet_s', 11.0),
    ('cell_lead_radps', -1.0), ('cell_lead_radps', None),
])
def test_the_cells_parameters_are_validated(name, value):
    with pytest.raises(ValueError, match=name):
        PushObserver(PARAMS, VISCOUS, **{name: value})


def test_cells_tell_nothing_with_the_body_beyond_horizontal() -> None:
    obs = PushObserver(PARAMS, VISCOUS, COULOMB, cell_bandwidth_radps=200.0)
    assert math.isnan(obs.cell_moment(2.0, 0.0, 0.0, 0.1, 2.0))  # cos(theta) < 0
    assert math.isnan(obs.cell_moment_nm)
    assert math.isfinite(obs.cell_moment(0.0, 0.0, 0.0, 0.1, 0.0))


def test_a_hold_waits_for_the_joints_rest_again_before_using_the_cells() -> None:
    obs = PushObserver(PARAMS, VISCOUS, COULOMB, cell_bandwidth_radps=200.0,
                       cell_quiet_s=0.05)
    for _ in range(100):  # at rest 0.1 s: the cells in use
        obs.update(DT, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert math.isfinite(obs.cell_moment_nm)
    obs.hold(0.0, 0.0)  # a ground step followed elsewhere
    used = []
    for _ in range(80):
        obs.update(DT, 0.0, 0.0, 0.0, 0.0, 0.0)
        used.append(math.isfinite(obs.cell_moment_nm))
    assert not any(used[:45]) and all(used[55:])  # 50 ms of rest first, then in use
