"""PlanePlant: unilateral contact switching (lift, land, fall), bilateral option, input checks."""

from __future__ import annotations

import math

import pytest

from biped_common.model import Contact, PlaneParams, PlanePlant, PlaneState

DT = 0.001


def test_upright_at_rest_stays_and_weight_is_shared():
    p = PlaneParams()
    plant = PlanePlant(p)
    for _ in range(100):
        f = plant.step(0.0, DT)
    assert plant.state == PlaneState(0.0, 0.0)
    assert (plant.theta_rad, plant.dtheta_radps, plant.contact) == (0.0, 0.0, Contact.FLAT)
    assert f.heel_n == pytest.approx(p.total_weight_n / 2, abs=1e-12)
    assert f.toe_n == pytest.approx(p.total_weight_n / 2, abs=1e-12)
    assert f.tangential_n == pytest.approx(0.0, abs=1e-12)


def test_positive_torque_raises_heel_force_eq_5():
    plant = PlanePlant(PlaneParams())
    f = plant.step(0.5, DT)
    assert f.heel_n - f.toe_n == pytest.approx(0.5 / 0.06, rel=1e-3)


def _hold(plant, torque, steps, **kw):
    seen = set()
    f = None
    for _ in range(steps):
        f = plant.step(torque, DT, **kw)
        seen.add(plant.contact)
    return f, seen


def test_heel_lifts_when_its_reaction_would_go_negative_then_lands_back():
    p = PlaneParams()
    plant = PlanePlant(p)
    # tau < -l (M+m) g makes F_H < 0 while flat: the foot pivots on its toe.
    lift = -p.foot_half_length_m * p.total_weight_n * 1.3
    f, seen = _hold(plant, lift, 30)
    assert plant.contact is Contact.ON_TOE
    assert plant.state.foot_angle_rad > 0.0
    assert f.heel_n == 0.0
    assert f.toe_n > 0.0
    # A moderate opposite torque brings the foot down: an inelastic landing back to flat.
    f, seen = _hold(plant, 0.5, 200)
    assert Contact.FLAT in seen
    # A large opposite torque flips it onto the heel.
    f, seen = _hold(plant, -lift, 50)
    assert Contact.ON_HEEL in seen
    # ... and with no torque at all the flat foot holds.
    plant.reset(PlaneState(0.0, 0.0, 0.001, -0.05, Contact.ON_TOE))
    f, seen = _hold(plant, 0.0, 200)
    assert plant.contact is Contact.FLAT
    assert plant.state.foot_angle_rad == 0.0
    assert f.heel_n > 0.0 and f.toe_n > 0.0


def test_toe_lifts_under_a_large_positive_torque():
    p = PlaneParams()
    plant = PlanePlant(p)
    f, _ = _hold(plant, p.foot_half_length_m * p.total_weight_n * 1.3, 30)
    assert plant.contact is Contact.ON_HEEL
    assert plant.state.foot_angle_rad < 0.0
    assert f.toe_n == 0.0 and f.heel_n > 0.0


def test_sustained_lift_falls_and_freezes():
    p = PlaneParams()
    plant = PlanePlant(p)
    f, seen = _hold(plant, -p.foot_half_length_m * p.total_weight_n * 1.5, 3000)
    assert Contact.ON_TOE in seen
    assert plant.contact is Contact.FALLEN
    frozen = plant.state
    f = plant.step(0.0, DT)
    assert plant.state == frozen
    assert (f.heel_n, f.toe_n, f.tangential_n) == (0.0, 0.0, 0.0)


def test_no_torque_on_a_slope_falls_forward_with_the_foot_flat_at_h_0():
    # tau = 0 with h = 0 keeps F_H = F_T (eq. 6), so the foot never lifts: the body falls.
    plant = PlanePlant(PlaneParams())
    _, seen = _hold(plant, 0.0, 2000, ground_tilt_rad=0.1)
    assert Contact.ON_TOE not in seen and Contact.ON_HEEL not in seen
    assert plant.contact is Contact.FALLEN
    assert plant.state.theta_rad > PlaneParams().fall_body_angle_rad


def test_bilateral_contact_never_lifts_and_reports_negative_reactions():
    p = PlaneParams(bilateral_contact=True)
    plant = PlanePlant(p)
    f, seen = _hold(plant, -p.foot_half_length_m * p.total_weight_n * 1.3, 30)
    assert seen == {Contact.FLAT}
    assert f.heel_n < 0.0


def test_a_push_is_a_force_on_the_body_com():
    p = PlaneParams()
    plant = PlanePlant(p)
    f = plant.step(0.0, DT, push_z_n=-10.0)   # pushing down adds weight
    assert f.total_n == pytest.approx(p.total_weight_n + 10.0, rel=1e-6)
    plant.reset()
    plant.step(0.0, DT, push_x_n=5.0)
    assert plant.state.dtheta_radps > 0.0     # pushed toward the toe


@pytest.mark.parametrize(
    ('args', 'words'),
    [
        ((math.nan, DT), 'non-finite plant input'),
        ((0.0, DT, math.inf), 'non-finite plant input'),
        ((0.0, 0.0), r'dt_s must be in \(0, 0.1\]'),
        ((0.0, -DT), r'dt_s must be in \(0, 0.1\]'),
        ((0.0, 1.0), r'dt_s must be in \(0, 0.1\]'),
    ],
)
def test_bad_step_input(args, words):
    with pytest.raises(ValueError, match=words):
        PlanePlant(PlaneParams()).step(*args)


def test_bad_construction():
    with pytest.raises(ValueError, match='params must be a PlaneParams'):
        PlanePlant({'body_mass_kg': 4.0})
    with pytest.raises(ValueError, match='state must be a PlaneState'):
        PlanePlant(PlaneParams(), (0.0, 0.0))


def test_stepper_advance_is_one_step_of_run():
    """`advance` (the plant's per-step path) gives exactly `run`'s numbers, in every contact."""
    import random

    from biped_common.law_kernels import constant_torque_coefficients
    from biped_common.model.dynamics import model_constants
    from biped_common.model.stepper import make_scalar_stepper

    stepper = make_scalar_stepper(model_constants(PlaneParams()),
                                  constant_torque_coefficients(0.0))
    rng = random.Random(4)
    transitions = set()
    for _ in range(3000):
        x = (rng.uniform(-1.3, 1.3), rng.uniform(-8, 8), rng.choice([0.0, rng.uniform(-0.6, 0.6)]),
             rng.choice([0.0, rng.uniform(-5, 5)]), 0.0, rng.randrange(4))
        h = rng.choice([1e-3, 1e-2, 0.1])
        loads = [rng.uniform(-30, 30) for _ in range(6)]
        b0 = rng.uniform(-20, 20)
        state, _ = stepper.run(*x, h, *([v] for v in loads), b0)
        got = stepper.advance(*x, h, *loads, b0)
        assert [repr(v) for v in got] == [repr(v) for v in state]
        transitions.add((x[5], state[5]))
    assert {c for c, _ in transitions} == {0, 1, 2, 3}
    assert {c for _, c in transitions} == {0, 1, 2, 3}
