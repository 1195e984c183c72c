"""An upper bound of the push tolerance: the constrained law told the push's moment exactly.

The push of `bench_loop` (on the body's CoM along x, rising in 10 ms at 2.5 s and held 3 s,
survived = still in BALANCE at the end), run with the constrained law as shipped except that
its push observer's feed-forward is replaced by an **oracle**: the true push's moment on the
body, ``-F(t - delay) L`` (L the CoM's height above the ankle), `delay` after it happens. The
torque is still bounded by the CoP polygon (margin `cop_margin_m`, default 10 mm) and the
joints' limit, so what it shows is what an ankle strategy within the robot's limits could do
if it knew the push `delay` after it started: how soon a push must be known to reach a given
figure. Each delay's largest push is found by `bench_loop`'s bisection ([0, 16] N, six
halvings: 0.25 N). Printed, never asserted:

    python bench/push_bound.py            # every delay, both signs (a few minutes)
    python bench/push_bound.py --quick    # every delay, forward only
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_loop import BRACKETS, Trial, _spec

#: The oracle's delays after the push's start, s.
DELAYS_S = (0.0, 0.005, 0.01, 0.015, 0.02, 0.025)


def survives(size_n: float, delay_s: float) -> bool:
    """One push trial with the oracle's feed-forward `delay_s` late; survived?"""
    from biped_balance.lockstep.runner import LockstepRunner

    runner = LockstepRunner(_spec(Trial('constrained', 'push', size_n)), stage_timing=False)
    sup = runner.supervisor
    scenario = runner.mock.scenario
    length_m = sup.config.params('sagittal').com_distance_m
    observed = sup._push_feedforward

    def oracle(index: int, *args: Any) -> float:
        ff = observed(index, *args)  # the observer still runs (its state unused)
        if index != 0:
            return ff
        return -scenario.push_x(runner.k * 1e-3 - delay_s) * length_m

    sup._push_feedforward = oracle  # type: ignore[method-assign]
    result = runner.run()
    return result.survived


def bisect(delay_s: float, sign: float, steps: int = 6) -> float:
    """The largest |push| in [0, 16] N the oracle survives, to 0.25 N."""
    lo, hi = 0.0, BRACKETS['push']
    if survives(sign * hi, delay_s):
        return hi
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        if survives(sign * mid, delay_s):
            lo = mid
        else:
            hi = mid
    return lo


def main(argv: list[str]) -> int:
    """Print each delay's largest push, per sign."""
    from balance_controller.control_law.constrained import no_tip_push_n
    from biped_balance.lockstep.scenarios import RunSpec
    from biped_balance.loop.spec import mock_plane_params

    bound = no_tip_push_n(mock_plane_params(RunSpec(name='model'))['sagittal'])
    signs = (1.0,) if '--quick' in argv else (1.0, -1.0)
    for delay in DELAYS_S:
        for sign in signs:
            value = bisect(delay, sign)
            print(f"push_bound.delay_{delay * 1e3:.0f}ms.{'forward' if sign > 0 else 'backward'}"
                  f'  {value:6.3f} N  ({value / bound:.2f} x the no-tip bound {bound:.2f} N)',
                  flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
