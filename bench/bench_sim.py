"""Simulator speed: one 15 s run, a 1000-lane batch, and the batch against scipy's solve_ivp."""

from __future__ import annotations

import itertools
import math
import sys
import time

import numpy as np
from scipy.integrate import solve_ivp

from balance_controller.control_law.laws import BalanceLaw
from balance_controller.simulation import simulate, simulate_batch
from biped_common.model.loads import PiecewiseLinearProfile, ramp_profile
from biped_common.model.params import PlaneParams

SEED = 20170101
#: Distinct slope profiles shared by the lanes (half steps, half ramps).
N_SCENARIOS = 10


def _lanes(n: int) -> tuple[dict[str, np.ndarray], list[PiecewiseLinearProfile]]:
    """Random parameter sets around Table 1, each under one of N_SCENARIOS slope profiles.

    The scenarios (steps and ramps of the slope, starting at 0, 0.5 or 1 s) are shared
    objects, as in a parameter sweep under a few load cases; every lane has its own gains,
    compensation error, inertia and foot mass.
    """
    rng = np.random.default_rng(SEED)
    lanes = {
        'kd': rng.uniform(0.8, 3.0, n),
        'kp': rng.uniform(6.5, 30.0, n),
        'kf': rng.uniform(0.02, 0.2, n),
        'dalpha_rad': rng.uniform(-0.1, 0.05, n),
        'body_inertia_kgm2': rng.uniform(0.1, 0.3, n),
        'foot_mass_kg': rng.uniform(0.05, 0.3, n),
    }
    alpha = rng.uniform(0.02, 0.15, N_SCENARIOS)
    onset = rng.choice([0.0, 0.5, 1.0], N_SCENARIOS)
    ramp = np.where(np.arange(N_SCENARIOS) % 2 == 0, 0.0, rng.uniform(0.2, 2.0, N_SCENARIOS))
    scenarios = [ramp_profile(float(a), float(t), float(r))
                 for a, t, r in zip(alpha, onset, ramp, strict=True)]
    return lanes, [scenarios[i % N_SCENARIOS] for i in range(n)]


def _reference_final_theta(params: PlaneParams, law: BalanceLaw,
                           slope: PiecewiseLinearProfile, duration_s: float) -> float:
    """Final theta by solve_ivp (RK45, rtol 1e-6) on eqs. 3-5 with both contacts held.

    Written here from the paper's equations, independently of the simulator's kernels; the
    slope profile is integrated piecewise between its breakpoints (where it has kinks or
    steps), restarting the solver at each one.
    """
    mass, length, inertia = params.body_mass_kg, params.com_distance_m, params.body_inertia_kgm2
    g, half = params.gravity_mps2, params.foot_half_length_m
    mgl = mass * g * length
    comp = law.compensation_moment_nm(params)
    kd, kp, kf, theta_d, dalpha = law.kd, law.kp, law.kf, law.theta_d_rad, law.dalpha_rad
    times = np.asarray(slope.times_s)

    def rhs_for(t_a: float, a_a: float, rate: float):
        def rhs(t: float, x: np.ndarray) -> list[float]:
            theta, omega, z = x
            alpha = a_a + rate * (t - t_a)
            fx = mass * g * math.sin(alpha)
            fy = mass * g * (1.0 - math.cos(alpha))
            s, c = math.sin(theta), math.cos(theta)
            tau = (-kd * omega + kp * (theta_d - theta) + kf * z
                   - comp * (math.sin(theta) * math.cos(dalpha) - c * math.sin(dalpha)))
            ddtheta = (mgl * s + fx * length * c - fy * length * s + tau) / inertia  # (3)
            return [omega, ddtheta, tau / half]  # F_H - F_T = tau / l, (5)-(6)
        return rhs

    edges = [0.0] + [float(t) for t in times if 0.0 < t < duration_s] + [duration_s]
    x = np.zeros(3)
    for t_a, t_b in itertools.pairwise(edges):
        if t_b <= t_a:
            continue
        a_a = float(slope.sample(np.array([t_a]))[0])
        a_b = float(slope.sample(np.array([t_b]), left=True)[0])
        rate = (a_b - a_a) / (t_b - t_a)
        sol = solve_ivp(rhs_for(t_a, a_a, rate), (t_a, t_b), x, method='RK45', rtol=1e-6,
                        atol=1e-9)
        if not sol.success:
            msg = f'solve_ivp failed: {sol.message}'
            raise RuntimeError(msg)
        x = sol.y[:, -1]
    return float(x[0])


def run(quick: bool) -> list[dict]:
    """Return the four simulator figures (quick: shorter runs, fewer lanes)."""
    duration = 2.0 if quick else 15.0
    n_lanes = 40 if quick else 1000
    params = PlaneParams()
    law = BalanceLaw()

    simulate(params, law, slope=0.1, duration_s=0.1)  # warm-up (imports, caches)
    single_wall = math.inf
    for _ in range(1 if quick else 3):  # best of 3: the machine is shared
        start = time.perf_counter()
        simulate(params, law, slope=0.1, duration_s=duration)
        single_wall = min(single_wall, time.perf_counter() - start)

    lanes, slopes = _lanes(n_lanes)
    start = time.perf_counter()
    batch = simulate_batch(params, law, lanes, slope=slopes, duration_s=duration)
    batch_wall = time.perf_counter() - start

    held = ~np.asarray(batch.summary_arrays['contact_lost'], dtype=bool)
    held &= ~np.asarray(batch.fell, dtype=bool)
    start = time.perf_counter()
    diffs = []
    for i in range(n_lanes):
        lane_params = PlaneParams(body_inertia_kgm2=float(lanes['body_inertia_kgm2'][i]),
                                  foot_mass_kg=float(lanes['foot_mass_kg'][i]))
        lane_law = BalanceLaw(kd=float(lanes['kd'][i]), kp=float(lanes['kp'][i]),
                              kf=float(lanes['kf'][i]),
                              dalpha_rad=float(lanes['dalpha_rad'][i]))
        ref = _reference_final_theta(lane_params, lane_law, slopes[i], duration)
        if held[i]:
            diffs.append(abs(ref - batch.summaries[i]['final_theta']))
    ivp_wall = time.perf_counter() - start
    max_diff = max(diffs) if diffs else math.nan
    print(f'bench_sim: {n_lanes} lanes x {duration:g} s: batch {batch_wall:.2f} s wall, '
          f'solve_ivp loop {ivp_wall:.1f} s wall, contact held in {len(diffs)} lanes',
          file=sys.stderr)
    return [
        {'name': 'sim.single_realtime_factor', 'value': duration / single_wall,
         'unit': 'sim_s/wall_s'},
        {'name': 'sim.batch_realtime_factor', 'value': n_lanes * duration / batch_wall,
         'unit': 'lane_s/wall_s'},
        {'name': 'sim.batch_vs_solve_ivp_speedup', 'value': ivp_wall / batch_wall,
         'unit': 'x'},
        {'name': 'sim.batch_vs_solve_ivp_max_diff_rad', 'value': max_diff, 'unit': 'rad'},
    ]


if __name__ == '__main__':
    for row in run(quick='--quick' in sys.argv):
        print(row)
