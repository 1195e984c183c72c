"""M g L identified in HOLD on the mock (its true parameters perturbed), and its use."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest

from balance_controller.identification import HoldIdentifier, excitation_rad
from balance_controller.identification import hold as hold_module
from balance_controller.supervisor import PLANES
from biped_balance.lockstep.run_spec import PILOT_SLOPE_RAD
from biped_balance.lockstep.scenarios import builtin_scenario
from biped_balance.loop import build_cycle, lockstep_spec
from biped_balance.loop.spec import mock_plane_params

#: 'push' is flat ground and still until 5 s: the hold (2 s) sees no disturbance.
FLAT = builtin_scenario('push').runs[0]
#: Ground pitched 0.11 rad up-slope during the whole hold (flattened at 10 s).
SLOPE = builtin_scenario('pilot-slope').runs[0]
#: After the faded hold on the pilot slope, the x1.2 CoM-height mock's |CoP x| from 2.5 s
#: to 6 s stays below this, m (unfaded: 66 mm and a FAULT at 3.2 s).
PEAK_AFTER_HOLD_M = 0.02


def perturbed_robot(mass_f: float = 1.0, height_f: float = 1.0) -> dict[str, float]:
    """The mock's `robot` section with its body mass and CoM height scaled.

    A taller body's inertia is scaled with the height's square, keeping it above M L^2 (as
    `bench/ident_slope.py` does).
    """
    robot = {'body_mass_kg': 3.62 * mass_f, 'com_height_m': 0.15 * height_f}
    if height_f > 1.0:
        robot |= {'body_inertia_sagittal_kgm2': 0.097 * height_f ** 2,
                  'body_inertia_frontal_kgm2': 0.119 * height_f ** 2}
    return robot


def hold(mass_f: float = 1.0, height_f: float = 1.0, *, base=FLAT, seed: int = 0,
         **supervisor):
    """Run the hold and the first 0.1 s of BALANCE; the supervisor and the true M g L."""
    robot = perturbed_robot(mass_f, height_f)
    spec = lockstep_spec(base)  # the supervisor's model: the nominal robot's
    run = dataclasses.replace(base, mock={'robot': robot}, duration_s=3.0, seed=seed)
    spec = dataclasses.replace(spec, run=run, supervisor=dataclasses.replace(
        spec.supervisor, unstable_gains='warn', **supervisor))
    cycle, rig = build_cycle(spec)
    cycle.open(0.0)
    try:
        for k in range(2100):
            cycle.step(k * 0.001)
    finally:
        cycle.close()
    truth = {p: rig.mock.physics.plane_params[p].gravity_moment_nm for p in PLANES}
    return cycle.supervisor, truth


def test_the_paper_hold_by_default_collects_nothing() -> None:
    sup, _ = hold()
    assert sup.identification == {} and not sup._identifying


def test_without_a_setpoint_excitation_the_hold_does_not_identify_g() -> None:
    sup, truth = hold(gravity_model='identified')
    for plane in PLANES:
        e = sup.identification[plane]
        assert not e.identified
        assert 'setpoint excitation' in e.reason
        # still on flat ground, nothing to fit (0); sagging on a slope, the PD's stiffness
        # (docs/identification.md): never G, and reported so
        g = e.gravity_moment_nm
        assert not math.isfinite(g) or abs(g / truth[plane] - 1.0) > 0.5


@pytest.mark.parametrize(('mass_f', 'height_f'), [(1.2, 1.0), (0.8, 1.0), (1.0, 1.2),
                                                  (1.0, 0.8)])
def test_with_the_excitation_g_is_within_5_percent_of_the_perturbed_mock(
        mass_f: float, height_f: float) -> None:
    sup, truth = hold(mass_f, height_f, hold_excitation_rad=0.05)
    for plane in PLANES:
        e = sup.identification[plane]
        err = e.gravity_moment_nm / truth[plane] - 1.0
        assert abs(err) < 0.05, (plane, e)
        assert e.identified, e.reason
        assert abs(e.gravity_moment_nm - truth[plane]) < 1.5 * e.gravity_moment_ci_nm + 0.05
        assert abs(e.cop_offset_m) < 2e-3  # flat ground, CoM over the ankle: no offset


@pytest.mark.parametrize(('mass_f', 'height_f'), [(1.2, 1.0), (0.8, 1.0), (1.0, 1.2),
                                                  (1.0, 0.8)])
def test_on_the_pilot_slope_g_is_within_5_percent_and_within_0_2_percent(
        mass_f: float, height_f: float) -> None:
    """The slope's gravity moment is G sin(theta + alpha), and the encoder is quantised.

    Seed 1, where the first form of the fit (G sin(theta) plus an offset torque, the rate
    over +-5 samples, the other columns unaveraged) was +4.3, +5.2, +6.7 and +6.8 % high in
    the sagittal plane, its 95 % half-width 3.2 to 5.3 % (covering none of them). The fit
    now is within 0.2 % (-0.15 to +0.07 % over 25 seeds of each mock); its half-width is
    0.02-0.15 %. It covered the frontal error in all 125 slope holds of the five mocks,
    asserted here; the sagittal in 110 of the 125 (88 %: the encoder's step where the angle
    turns is shared by the rows, not in the residual), not in this seed's on the x0.8 CoM
    height (-0.116 % against 0.090 %), so not asserted: docs/calibration.md has the
    coverage. The fit also sees the slope: the sagittal gravity lean is the ground's
    -0.11 rad.
    """
    sup, truth = hold(mass_f, height_f, base=SLOPE, seed=1, hold_excitation_rad=0.05)
    for plane in PLANES:
        e = sup.identification[plane]
        assert e.identified, e.reason
        err_nm = e.gravity_moment_nm - truth[plane]
        assert abs(err_nm) < 0.05 * truth[plane], (plane, e)
        assert abs(err_nm) < 0.002 * truth[plane], (plane, e)
        assert 0.0 < e.gravity_moment_ci_nm < 0.002 * truth[plane], (plane, e)
    frontal = sup.identification['frontal']
    assert abs(frontal.gravity_moment_nm - truth['frontal']) < frontal.gravity_moment_ci_nm
    lean = {p: sup.identification[p].gravity_lean_rad for p in PLANES}
    assert lean['sagittal'] == pytest.approx(-PILOT_SLOPE_RAD, abs=0.003)
    assert lean['frontal'] == pytest.approx(0.0, abs=0.003)


def test_gravity_model_identified_uses_the_estimate_and_model_keeps_the_model() -> None:
    sup, truth = hold(1.2, 1.0, hold_excitation_rad=0.05, gravity_model='identified')
    for plane in PLANES:
        g = sup.identified_gravity_moment_nm[plane]
        assert g == sup.identification[plane].gravity_moment_nm
        assert sup._ctrl[plane].law.gravity_moment_nm == g
        assert abs(g / truth[plane] - 1.0) < 0.05
    sup, _ = hold(1.2, 1.0, hold_excitation_rad=0.05)  # gravity_model 'model' (default)
    assert sup.identified_gravity_moment_nm == {}
    assert all(sup._ctrl[p].law.gravity_moment_nm is None for p in PLANES)


def test_identified_without_excitation_falls_back_to_the_model_with_the_reason() -> None:
    sup, _ = hold(gravity_model='identified')
    assert sup.identified_gravity_moment_nm == {}
    assert all(sup._ctrl[p].law.gravity_moment_nm is None for p in PLANES)
    assert all(not e.identified for e in sup.identification.values())


def test_the_new_supervisor_options_are_validated() -> None:
    spec = lockstep_spec(FLAT)
    for kwargs, match in (({'gravity_model': 'guessed'}, 'gravity_model must be one of'),
                          ({'hold_excitation_rad': 0.2}, 'hold_excitation_rad must be <= 0.1'),
                          ({'hold_excitation_rad': -0.01}, 'hold_excitation_rad'),
                          ({'identification_max_relative_ci': 0.0},
                           'identification_max_relative_ci')):
        with pytest.raises(ValueError, match=match):
            dataclasses.replace(spec.supervisor, **kwargs)


def test_the_identifier_on_a_synthetic_excited_plant() -> None:
    """An exact plant with a known G: the estimate and its interval cover it."""
    rng = np.random.default_rng(1)
    g_true, inertia, b, c = 5.0, 0.1, 0.3, 0.02
    ident = HoldIdentifier()
    theta, omega, t = 0.0, 0.0, 0.0
    for k in range(2000):
        ref = 0.05 * math.sin(4 * math.pi * k / 2000)
        tau = 20.0 * (ref - theta) - 0.4 * omega
        acc = (tau + g_true * math.sin(theta) - c - b * omega) / inertia
        ident.add(t, theta + 1e-5 * rng.standard_normal(), omega, tau, excitation_rad=0.05)
        omega += acc * 1e-3
        theta += omega * 1e-3
        t += 1e-3
    e = ident.estimate()
    assert e.identified, e.reason
    assert e.gravity_moment_nm == pytest.approx(g_true, rel=0.02)
    assert e.offset_torque_nm == pytest.approx(c, abs=0.01)
    short = HoldIdentifier()
    short.add(0.0, 0.0, 0.0, 0.0, excitation_rad=0.05)
    assert 'too short' in short.estimate().reason


def test_the_identifier_on_a_synthetic_plant_on_a_slope_with_a_quantised_angle() -> None:
    """Gravity G sin(theta + alpha), the angle in encoder steps: G and alpha both found.

    A ground tilted by alpha = 0.2 rad, the body held upright (theta about -alpha), the
    angle rounded to 56 urad (the sagittal ankle's encoder step, two joints averaged). The
    first form of the fit (G sin(theta) plus an offset, the rate over +-5 samples) was
    +4.1 % high here, its half-width 2.9 %: +2.4 % with the exact angle (the tangent of
    sin(theta + alpha) at theta = -alpha taken for G sin(theta)), +1.9 % on flat ground with
    the quantised angle (the rate's noise in the inertia column).
    """
    g_true, inertia, b, alpha, step_rad = 5.0, 0.1, 0.3, 0.2, 5.6e-5
    ident = HoldIdentifier()
    theta, omega, t = -alpha, 0.0, 0.0
    for _ in range(2000):
        ref = -alpha + excitation_rad(0.05, t, 2.0)
        measured = step_rad * round(theta / step_rad)
        tau = 20.0 * (ref - measured) - 0.4 * omega
        acc = (tau + g_true * math.sin(theta + alpha) - b * omega) / inertia
        ident.add(t, measured, omega, tau, excitation_rad=0.05)
        omega += acc * 1e-3
        theta += omega * 1e-3
        t += 1e-3
    e = ident.estimate()
    assert e.identified, e.reason
    assert e.gravity_moment_nm == pytest.approx(g_true, rel=0.005)
    assert abs(e.gravity_moment_nm - g_true) < e.gravity_moment_ci_nm
    assert e.gravity_lean_rad == pytest.approx(alpha, abs=0.002)
    assert e.offset_torque_nm == pytest.approx(-g_true * math.sin(alpha), rel=0.02)


#: The delayed plant's M g L, N m.
G_DELAYED = 5.0


def delayed_plant_hold(lag_periods: int, **identifier: object) -> HoldIdentifier:
    """A sloped plant whose torque acts `lag_periods` periods late (then held for one).

    The angle in the sagittal encoder's steps; Coulomb friction c tanh(w / 0.01) on top of
    the viscous; the body stepped at 0.1 ms between the 1 ms samples.
    """
    g_true, inertia, b, c, alpha, step_rad = G_DELAYED, 0.1, 0.3, 0.03, 0.1, 5.6e-5
    ident = HoldIdentifier(**identifier)
    theta, omega, t = -alpha, 0.0, 0.0
    queue = [0.0] * lag_periods
    for _ in range(2000):
        measured = step_rad * round(theta / step_rad)
        tau = 20.0 * (-alpha + excitation_rad(0.05, t, 2.0) - measured) - 0.4 * omega
        ident.add(t, measured, omega, tau, excitation_rad=0.05)
        queue.append(tau)
        applied = queue.pop(0)
        for _ in range(10):
            acc = (applied + g_true * math.sin(theta + alpha) - b * omega
                   - c * math.tanh(omega / 0.01)) / inertia
            omega += acc * 1e-4
            theta += omega * 1e-4
        t += 1e-3
    return ident


def test_the_identifier_measures_the_torque_delay_and_g_is_not_biased_by_it() -> None:
    """The torque acts over the third period after its sample: 2.5 ms after it.

    Taken as acting at once, the delay is a row error of d times the torque's change, and
    the PD's torque is a function of theta: G comes out 0.33 % high here. Fitted, the delay
    is found and G is within 0.1 %. The plant's semi-implicit Euler steps (the angle
    integrates the rate already stepped) advance its response by half a step, 0.05 ms: the
    delay it shows is 2.45 ms (with 100 steps a period, 2.504 +- 0.038 ms).
    """
    e = delayed_plant_hold(2).estimate()
    assert e.identified, e.reason
    assert e.torque_delay_s == pytest.approx(2.45e-3, abs=2e-4)
    assert 0.0 < e.torque_delay_ci_s < 1e-3
    assert abs(e.torque_delay_s - 2.45e-3) < e.torque_delay_ci_s
    assert abs(e.gravity_moment_nm / G_DELAYED - 1.0) < 0.001, e
    assert abs(e.gravity_moment_nm - G_DELAYED) < e.gravity_moment_ci_nm
    at_once = delayed_plant_hold(0).estimate()  # acts over the first period: 0.5 ms
    assert at_once.torque_delay_s == pytest.approx(0.45e-3, abs=2e-4)
    unfitted = delayed_plant_hold(2, fit_torque_delay=False).estimate()
    assert math.isnan(unfitted.torque_delay_s)
    assert unfitted.gravity_moment_nm / G_DELAYED - 1.0 > 0.0025, unfitted


@pytest.mark.parametrize('clock', [
    lambda k, t: t - 0.5 if k >= 1000 else t,  # stepping back 0.5 s
    # exactly the triangle's box (120 periods) or the friction rate's (10) back: a span of
    # zero time, whose box must not spoil the rest of the hold through the second box's sum
    lambda k, t: t - 0.12 if k >= 1000 else t,
    lambda k, t: t - 0.01 if k >= 1000 else t,
    lambda k, t: 1.0 if 1000 <= k < 1200 else t,  # stalled for 200 samples
    lambda k, t: t + 0.3 if k >= 1000 else t,  # a jump forward
], ids=['back 0.5 s', 'back 120 periods', 'back 10 periods', 'stalled', 'forward 0.3 s'])
def test_a_clock_stepping_back_mid_hold_costs_its_windows_not_the_fit(clock) -> None:
    ident = delayed_plant_hold(2)
    whole = ident.estimate()
    # times of whole milliseconds, so that the steps make spans of exactly zero time
    ident._samples = [(clock(k, round(t * 1000.0) / 1000.0), *rest)
                      for k, (t, *rest) in enumerate(ident._samples)]
    with warnings.catch_warnings():
        warnings.simplefilter('error')  # no division by a zero span reaches numpy's warnings
        e = ident.estimate()
    assert e.identified, e.reason
    assert e.windows < whole.windows
    assert abs(e.gravity_moment_nm / G_DELAYED - 1.0) < 0.002, e
    assert e.torque_delay_s == pytest.approx(2.45e-3, abs=3e-4)


def test_a_torque_delay_no_drive_has_is_not_identified() -> None:
    """25.5 ms: found, and G with it, but refused (the model's G is used instead)."""
    e = delayed_plant_hold(25).estimate()
    assert e.torque_delay_s == pytest.approx(25.5e-3, abs=1e-3)
    assert not e.identified
    assert "the torque's delay came out" in e.reason
    assert delayed_plant_hold(15).estimate().identified


def test_a_still_hold_reports_no_delay() -> None:
    ident = HoldIdentifier()
    for k in range(2000):
        ident.add(k * 1e-3, 0.01, 0.0, 0.5, excitation_rad=0.05)
    e = ident.estimate()
    assert not e.identified
    assert math.isnan(e.torque_delay_s) and math.isnan(e.torque_delay_ci_s)


def test_the_identifier_validates_its_friction_scales() -> None:
    for scales in ((), (0.0,), (0.01, math.nan), (-0.01,), (True,), ('0.01',), 0.0):
        with pytest.raises(ValueError, match='coulomb_smoothing_radps must be one or more'):
            HoldIdentifier(coulomb_smoothing_radps=scales)
    assert HoldIdentifier(coulomb_smoothing_radps=(0.01,)).coulomb_smoothing_radps == (0.01,)
    assert HoldIdentifier(coulomb_smoothing_radps=0.02).coulomb_smoothing_radps == (0.02,)
    scales = HoldIdentifier(coulomb_smoothing_radps=[np.float32(0.01)]).coulomb_smoothing_radps
    assert scales == pytest.approx((0.01,))


def test_the_identifier_validates_its_spans() -> None:
    for kwargs in ({'rate_span': 0}, {'coulomb_rate_span': 0}, {'rate_span': 2.5}):
        with pytest.raises(ValueError, match='span must be an int >= 1'):
            HoldIdentifier(**kwargs)


def test_the_identifier_validates_its_rate_kernel() -> None:
    for kernel in ('gauss', '', None, 2):
        with pytest.raises(ValueError, match='rate_kernel must be one of'):
            HoldIdentifier(rate_kernel=kernel)  # type: ignore[arg-type]
    assert HoldIdentifier().rate_kernel == 'triangle'


def test_the_triangle_kernel_averages_the_encoder_steps_the_box_takes_at_two_samples() -> None:
    """The box's rate is two quantised samples' difference; the triangle's, two means.

    On the delayed plant (the angle in the sagittal encoder's 56 urad steps), the box's
    rows carry the steps' noise: G -0.07 % +- 0.17 %, the delay 2.61 +- 0.23 ms. The
    triangle of the same span: G +0.02 % +- 0.03 %, the delay 2.43 +- 0.04 ms.
    """
    box = delayed_plant_hold(2, rate_kernel='box').estimate()
    tri = delayed_plant_hold(2).estimate()
    for e in (box, tri):
        assert e.identified, e.reason
        assert abs(e.gravity_moment_nm - G_DELAYED) < e.gravity_moment_ci_nm, e
    assert tri.gravity_moment_ci_nm < 0.3 * box.gravity_moment_ci_nm
    assert tri.torque_delay_ci_s < 0.3 * box.torque_delay_ci_s
    assert abs(tri.gravity_moment_nm / G_DELAYED - 1.0) < 0.0005, tri


def test_the_excitation_is_handed_over_still() -> None:
    """Full first period, second faded: setpoint and its rate are 0 when the law takes over."""
    amp, hold_s = 0.05, 2.0
    assert excitation_rad(amp, 0.25, hold_s) == pytest.approx(amp)  # first period's peak
    assert excitation_rad(amp, 0.75, hold_s) == pytest.approx(-amp)
    assert excitation_rad(amp, 1.25, hold_s) == pytest.approx(0.75 * amp)  # fading
    assert excitation_rad(amp, 1.75, hold_s) == pytest.approx(-0.25 * amp)
    xs = [excitation_rad(amp, k * 1e-3, hold_s) for k in range(2001)]
    assert max(abs(x) for x in xs) <= amp + 1e-12
    assert xs[0] == 0.0 and abs(xs[-1]) < 1e-12
    # the rate at the hand-over is about 0 (an unfaded sine ends at 4 pi amp / hold_s)
    rate_end = (xs[-1] - xs[-2]) / 1e-3
    assert abs(rate_end) < 0.01 * 4.0 * math.pi * amp / hold_s
    assert excitation_rad(0.0, 0.5, hold_s) == 0.0
    assert excitation_rad(amp, -0.1, hold_s) == excitation_rad(amp, 2.1, hold_s) == 0.0


def test_the_taller_robot_on_the_pilot_slope_balances_with_the_identification_on() -> None:
    """CoM height x1.2 (the paper's gains are linearly unstable for it): no fall after the hold.

    With an unfaded sine the body was handed over swinging and rocked into a FAULT at
    3.2 s (peak |CoP x| 66 mm); the faded excitation hands it over still.
    """
    base = builtin_scenario('pilot-slope').runs[0]
    robot = perturbed_robot(height_f=1.2)
    spec = lockstep_spec(base)
    run = dataclasses.replace(base, mock={'robot': robot}, duration_s=6.0)
    spec = dataclasses.replace(spec, run=run, supervisor=dataclasses.replace(
        spec.supervisor, unstable_gains='warn', gravity_model='identified',
        hold_excitation_rad=0.05))
    cycle, _ = build_cycle(spec)
    cycle.open(0.0)
    peak_m = 0.0
    try:
        for k in range(6000):
            rec = cycle.step(k * 0.001)
            if k >= 2500 and rec.est.valid:
                peak_m = max(peak_m, abs(rec.est.cop_x_in_base_m))
    finally:
        cycle.close()
    sup = cycle.supervisor
    assert [s.name for _, s, _ in sup.transitions] == ['INIT', 'HOLD', 'BALANCE']
    assert all(e.identified for e in sup.identification.values())
    assert peak_m < PEAK_AFTER_HOLD_M, peak_m


def pilot_slope_settling_s(model: str, seed: int, height_f: float) -> float:
    """The pilot slope on the mock with its CoM height scaled: its settling time, s.

    The time after the flattening (10 s) until |CoP x| stays within 2 mm, the supervisor
    holding the mock's true model (`true`) or the one identified in its hold (`identified`).
    """
    base = builtin_scenario('pilot-slope').runs[0]
    run = dataclasses.replace(base, mock={'robot': perturbed_robot(height_f=height_f)},
                              seed=seed, duration_s=20.0)
    spec = lockstep_spec(base)
    sup = dataclasses.replace(spec.supervisor, unstable_gains='warn')
    if model == 'true':
        true = mock_plane_params(run)
        sup = dataclasses.replace(sup, sagittal_params=true['sagittal'],
                                  frontal_params=true['frontal'])
    else:
        sup = dataclasses.replace(sup, gravity_model='identified', hold_excitation_rad=0.05)
    cycle, _ = build_cycle(dataclasses.replace(spec, run=run, supervisor=sup))
    last_outside_s = 10.0
    cycle.open(0.0)
    try:
        for k in range(20000):
            rec = cycle.step(k * 0.001)
            if (rec.now_s >= 10.0 and rec.est.valid
                    and abs(rec.est.cop_x_in_base_m) > 0.002):
                last_outside_s = rec.now_s
    finally:
        cycle.close()
    assert [s.name for _, s, _ in cycle.supervisor.transitions] == ['INIT', 'HOLD', 'BALANCE']
    if model == 'identified':
        assert all(e.identified for e in cycle.supervisor.identification.values())
    return last_outside_s - 10.0


@pytest.mark.parametrize(('height_f', 'seed', 'true_range_s'), [(0.8, 4, (5.0, 6.0)),
                                                                  (1.2, 16, (4.0, 5.0))])
def test_the_identified_compensation_settles_the_pilot_slope_no_worse_than_the_true_model(
        height_f: float, seed: int, true_range_s: tuple[float, float]) -> None:
    """Two seeds of the 50 per mock `bench/ident_slope.py` runs (docs/calibration.md).

    Each chosen where an earlier form settled later than the true model; both settle to
    the millisecond alike now, as 41 and 45 of the 50 seeds of these mocks do. The x0.8 CoM
    height (the smallest G), seed 4: the second form of the fit (the torque taken as acting
    at once, one Coulomb column, +-20 samples) was +0.31 % high and settled 0.169 s later.
    The x1.2 CoM height, seed 16: the third form (the rate a box of +-60 samples) was
    -0.12 % low and settled 0.048 s later (4.444 s against 4.396 s).
    """
    true_s = pilot_slope_settling_s('true', seed, height_f)
    identified_s = pilot_slope_settling_s('identified', seed, height_f)
    assert true_range_s[0] < true_s < true_range_s[1], true_s
    assert identified_s <= true_s, (identified_s, true_s)


def test_the_warm_up_solves(monkeypatch: pytest.MonkeyPatch) -> None:
    """The first least squares (numpy's: ~50 ms) is done when the supervisor is built.

    Not in the cycle that hands HOLD over to BALANCE.
    """
    solves = []
    real = hold_module._least_squares_cov

    def counted(x, y):
        solves.append(x.shape)
        return real(x, y)

    monkeypatch.setattr(hold_module, '_least_squares_cov', counted)
    HoldIdentifier.warm_up()
    assert len(solves) >= 2  # the fit and its refit with the torque shifted
    assert all(rows > cols for rows, cols in solves)
