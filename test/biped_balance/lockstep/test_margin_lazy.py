"""The supervisor's per-cycle tip warning and its lazily computed margin, on a recorded run.

The reference is the margin as the supervisor computed it every cycle before it was made
lazy (the CoP rate filter and `plane_margin` each cycle, from the cycle's CoP, torques,
angles and the torque of two commands back), replayed on the inputs and commands the
lockstep loop recorded: the cheap warning must come at the same cycles, and the margin
read every `margin_decimation` cycles must equal the reference there.
"""

from __future__ import annotations

import math

import pytest

from balance_controller.control_law.constrained import (
    COP_RATE_FILTER_S,
    CopLever,
    PlaneMargin,
    plane_margin,
)
from biped_balance.lockstep.runner import LockstepRunner
from biped_balance.lockstep.scenarios import RunSpec

#: The disturbance starts here, s (HOLD 2 s, then 0.5 s of BALANCE).
START_S = 2.5
DECIMATION = 10
NO = PlaneMargin(math.nan, math.nan, math.nan, False)


def _record(spec: RunSpec) -> tuple[LockstepRunner, list[tuple]]:
    """Run; per cycle (inputs, command, cheap warning, margin read every DECIMATION)."""
    runner = LockstepRunner(spec, stage_timing=False)
    sup = runner.supervisor
    update = sup.update
    rows: list[tuple] = []

    def recorded(now_s, inputs):
        cmd = update(now_s, inputs)
        margin = sup.margin if len(rows) % DECIMATION == 0 else None
        rows.append((inputs, cmd, sup.margin_warning, margin))
        return cmd

    sup.update = recorded
    runner.run()
    return runner, rows


def _reference(sup, rows: list[tuple]) -> list[tuple[PlaneMargin, PlaneMargin]]:
    """The per-cycle margin of the code before: the rate filter and plane_margin each cycle."""
    cfg = sup.config
    levers = (CopLever.of(cfg.params('sagittal')), CopLever.of(cfg.params('frontal')))
    mcfg = cfg.margin_config()
    period = cfg.control_period_s
    gain = period / (COP_RATE_FILTER_S + period)
    prev, rate, hist = None, [0.0, 0.0], [[0.0, 0.0], [0.0, 0.0]]
    out = []
    for inputs, cmd, _warn, _margin in rows:
        if not cmd.enabled:
            prev, rate, hist = None, [0.0, 0.0], [[0.0, 0.0], [0.0, 0.0]]
            out.append((NO, NO))
            continue
        cop = inputs.cop
        p = (cop.cop_x_in_base_m, cop.cop_y_in_base_m)
        ok = cop.valid and math.isfinite(p[0] + p[1])
        for i in range(2):
            rate[i] = (rate[i] + gain * ((p[i] - prev[i]) / period - rate[i])
                       if ok and prev is not None else 0.0)
        prev = p if ok else None
        taus = (cmd.sagittal_torque_nm, cmd.frontal_torque_nm)
        thetas = (cmd.sagittal_theta_rad, cmd.frontal_theta_rad)
        out.append(tuple(plane_margin(levers[i], mcfg, p[i], taus[i], thetas[i],
                                      cop.total_force_z_n, hist[i][0], ok, rate[i])
                         for i in range(2)))
        hist = [[hist[i][1], taus[i]] for i in range(2)]
    return out


def _same(a: PlaneMargin, b: PlaneMargin) -> bool:
    return all((x == y) or (math.isnan(x) and math.isnan(y)) for x, y in zip(a, b, strict=True))


@pytest.mark.parametrize(('law', 'damping_ratio', 'step_rad', 'observer'),
                         [('paper', 2.0, 0.2, 'off'), ('constrained', 0.0, 0.2, 'off'),
                          ('constrained', 2.0, 0.5, 'off'), ('constrained', 2.0, 0.5, 'on')])
def test_the_cheap_warning_and_the_lazy_margin_equal_the_per_cycle_margin(law, damping_ratio,
                                                                          step_rad, observer):
    # steps each law falls at: the damped constrained law survives 0.2 rad, with its ground
    # observer 0.49 rad; a step at the ankle limit makes it fall
    step = {'times_s': [0.0, START_S, START_S + 0.1], 'values': [0.0, 0.0, step_rad]}
    # (with the observer the fall comes later: the FAULT about 1.2 s after the step)
    after_s = 2.5 if observer == 'on' else 0.9
    spec = RunSpec(name=f'margin-{law}', duration_s=START_S + after_s, control_law=law,
                   ground_pitch=step, constrained_damping_ratio=damping_ratio,
                   ground_observer=observer)
    runner, rows = _record(spec)
    ref = _reference(runner.supervisor, rows)
    warned = [k for k, (_i, _c, warn, _m) in enumerate(rows) if any(warn)]
    ref_warned = [k for k, m in enumerate(ref) if m[0].warning or m[1].warning]
    assert ref_warned, 'the step must warn (else the test shows nothing)'
    assert any(not cmd.enabled for _i, cmd, _w, _m in rows[ref_warned[0]:]), 'it must fall'
    assert warned == ref_warned  # the same cycles, so the same first warning
    for k, (_i, _c, warn, _m) in enumerate(rows):
        assert warn == (ref[k][0].warning, ref[k][1].warning), k
    published = [(k, m) for k, (_i, _c, _w, m) in enumerate(rows) if m is not None]
    assert len(published) == len(rows) // DECIMATION + (len(rows) % DECIMATION > 0)
    for k, margin in published:
        assert _same(margin[0], ref[k][0]) and _same(margin[1], ref[k][1]), k
    assert sum(1 for _k, m in published if math.isfinite(m[0].edge_distance_m)) > 100


def test_the_cheap_warning_is_plane_margins_on_random_samples():
    """Each of the three tests (edge, extrapolated edge, headroom) decides some samples.

    The supervisor's per-cycle step (`_margins`) is driven directly with a crafted state
    (angles, the torque of two commands back, the previous CoP, so its rate filter gives a
    rate) and its warning compared with `plane_margin`'s; the lazy `margin` is that too.
    """
    import random
    from types import SimpleNamespace

    from balance_controller.control_law import BalanceLaw, LawKind
    from balance_controller.supervisor import BalanceSupervisor, SupervisorConfig
    from biped_common.model import PlaneParams

    law = BalanceLaw(kind=LawKind.GC_COP, kd=0.5, kp=20.0, kf=90.0)
    frontal = PlaneParams(foot_half_length_m=0.115)
    sup = BalanceSupervisor(SupervisorConfig(law, law, PlaneParams(), frontal))
    cfg = sup.config.margin_config()
    levers = (CopLever.of(sup.config.params('sagittal')), CopLever.of(frontal))
    rng = random.Random(7)
    decided = {'edge': 0, 'ahead': 0, 'headroom': 0}
    for _ in range(20000):
        cop = (rng.uniform(-0.08, 0.08), rng.uniform(-0.13, 0.13))
        tau = (rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0))
        theta = (rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5))
        fz = rng.uniform(1.0, 60.0)
        anchor = (tau[0] + rng.uniform(-1.0, 1.0), tau[1] + rng.uniform(-1.0, 1.0))
        step = (rng.uniform(-0.002, 0.002), rng.uniform(-0.002, 0.002))
        sup._last_planes = (theta[0], 0.0, theta[1], 0.0)
        sup._torque_history = ((anchor[0], 0.0), (anchor[1], 0.0))
        sup._cop_prev = (cop[0] - step[0], cop[1] - step[1])
        sup._cop_rate = (0.0, 0.0)
        sample = SimpleNamespace(cop_x_in_base_m=cop[0], cop_y_in_base_m=cop[1],
                                 total_force_z_n=fz)
        sup._margins(sample, True, tau[0], tau[1])
        rates = sup._cop_rate
        assert rates[0] != 0.0 or step[0] == 0.0
        lazy = sup.margin
        for i, lever in enumerate(levers):
            ref = plane_margin(lever, cfg, cop[i], tau[i], theta[i], fz, anchor[i], True,
                               rates[i])
            assert sup.margin_warning[i] == ref.warning, (i, cop, tau, theta, fz, anchor)
            assert _same(lazy[i], ref)
            edge = cfg.warn_edge_fraction * lever.half_length_m
            near = ref.edge_distance_m < edge
            ahead = lever.half_length_m - abs(cop[i] + cfg.horizon_s * rates[i]) < edge
            head = ref.headroom_nm < cfg.warn_headroom_fraction * ref.bound_nm
            if near and not (ahead or head):
                decided['edge'] += 1
            if ahead and not (near or head):
                decided['ahead'] += 1
            if head and not (near or ahead):
                decided['headroom'] += 1
    assert all(n > 100 for n in decided.values()), decided
