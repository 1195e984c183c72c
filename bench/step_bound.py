"""An upper bound of the step tolerance: an ankle strategy that knows what the robot cannot.

The sudden slope step of `bench_loop` (ground pitch ramped over 0.1 s, 0.5 s into BALANCE,
the pilot gains, survived = still in BALANCE 3 s later), run with the constrained law
given an **oracle**: the mock's true ground angle and rate added to the measured ankle
angle and rate, so the law's PD, its damping and its gravity compensation act on the
body's angle in space (the ground step no longer looks like a lean), plus any of:

- `friction`: the joints' friction fed forward (the mock's viscous 0.15 N·m·s/rad and
  Coulomb 0.03 N·m per joint, at the joint rate the command will meet: the body's rate in
  space minus the ground's rate two cycles ahead, the boards' latency);
- `no_integral`: the CoP integral held at 0 (law (20) centres the CoP: on a slope alpha
  that leans the body back by asin((h / L) sin(alpha)) in space, h the ankle height, which
  puts the ankle past the supervisor's 0.5 rad limit for steps above 0.35 rad on the mock).

Each variant's largest step (toe down and toe up) is found by the same bisection as
`bench_loop` ([0, 0.5] rad; 0.5 survived is reported as 0.5, a lower bound). The torque
is still the constrained law's, bounded by the CoP polygon and the joints' limit: what it
shows is what any ankle torque within the robot's limits could do when the controller knew
the ground. Printed, never asserted:

    python bench/step_bound.py            # all variants, both signs (minutes)
    python bench/step_bound.py --quick    # the full oracle only, toe down
"""

from __future__ import annotations

import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_loop import Trial, _spec

#: The mock's ankle pitch friction per joint (hardware_bridge.mock.params.DEFAULT_JOINTS).
VISCOUS_NMS_PER_RAD = 0.15
COULOMB_NM = 0.03
#: The Coulomb term's smoothing rate in the mock (its tanh(v / this)), rad/s.
COULOMB_SMOOTH_RADPS = 0.01
#: The command meets the joint this much later (the D/A board's latch), s.
LEAD_S = 0.002
#: The variants: (ground angle known, friction fed forward, integral held at 0).
VARIANTS = {
    'oracle': (True, True, True),
    'oracle_with_integral': (True, True, False),
    'oracle_without_friction': (True, False, True),
}
STEPS = 6
HI_RAD = 0.5


def _ground_rate(scenario: Any, t_s: float) -> float:
    return (scenario.ground_pitch(t_s + 5e-4) - scenario.ground_pitch(t_s - 5e-4)) / 1e-3


def survives(size_rad: float, variant: str) -> bool:
    """One step trial with the oracle `variant`; survived?"""
    from biped_balance.lockstep.runner import LockstepRunner

    ground, friction, no_integral = VARIANTS[variant]
    runner = LockstepRunner(_spec(Trial('constrained', 'step', size_rad)), stage_timing=False)
    ctrl = runner.supervisor._sag
    scenario = runner.mock.scenario
    update, torque_nm = ctrl.update, ctrl.torque_nm

    def known(theta: float, omega: float) -> tuple[float, float, float]:
        t = runner.k * 1e-3
        rate = _ground_rate(scenario, t)
        joint = omega + rate - _ground_rate(scenario, t + LEAD_S)
        ff = (2.0 * (VISCOUS_NMS_PER_RAD * joint
                     + COULOMB_NM * math.tanh(joint / COULOMB_SMOOTH_RADPS))
              if friction else 0.0)
        if ground:
            theta, omega = theta + scenario.ground_pitch(t), omega + rate
        return theta, omega, ff

    def oracle_update(dt: float, theta: float, omega: float, *rest: Any) -> float:
        theta, omega, ff = known(theta, omega)
        tau = update(dt, theta, omega, *rest) + ff
        if no_integral:
            ctrl.integral = 0.0
        return tau

    def oracle_torque(theta: float, omega: float) -> float:
        theta, omega, ff = known(theta, omega)
        return torque_nm(theta, omega) + ff

    ctrl.update = oracle_update  # type: ignore[method-assign]
    ctrl.torque_nm = oracle_torque  # type: ignore[method-assign]
    result = runner.run()
    return result.survived


def bisect(args: tuple[str, float, int]) -> float:
    """The largest |step| in [0, HI_RAD] the variant survives, to HI_RAD / 2**steps."""
    variant, sign, steps = args
    lo, hi = 0.0, HI_RAD
    if survives(sign * hi, variant):
        return hi
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        if survives(sign * mid, variant):
            lo = mid
        else:
            hi = mid
    return lo


def main(argv: list[str]) -> int:
    """Bisect each variant and sign; print the figures."""
    quick = '--quick' in argv
    variants = ('oracle',) if quick else tuple(VARIANTS)
    signs = (1.0,) if quick else (1.0, -1.0)
    jobs = [(v, s, 2 if quick else STEPS) for v in variants for s in signs]
    with ProcessPoolExecutor(max_workers=2) as pool:
        found = list(pool.map(bisect, jobs))
    for (variant, sign, _), value in zip(jobs, found, strict=True):
        name = 'toe_down' if sign > 0 else 'toe_up'
        print(f'step_bound.{variant}.{name:<8} {value:10.4f} rad', flush=True)
    print(f'step_bound.resolution_rad     {HI_RAD / 2 ** jobs[0][2]:10.4f} rad')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
