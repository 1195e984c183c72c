"""M g L and the offsets of one plane from the PD hold: least squares with a confidence interval.

During the hold the body is held by the ankle PD. One plane's rigid-body balance about the
ankle, integrated over a window [t0, t1] of the samples (no acceleration needed):

    I (w1 - w0) = int tau(t - d) dt + int (A sin(theta) + B cos(theta)) dt
                  - b (theta1 - theta0) - sum_k F_k int tanh(w / w_k) dt

with tau the commanded ankle torque of the plane and d its delay, b the drives' viscous
damping, F_k their Coulomb friction at two rate scales w_k (its shape near zero speed),
and A sin(theta) + B cos(theta) = G sin(theta + phi) the gravity moment: G = M g L =
hypot(A, B), phi = atan2(B, A) the lean of the gravity from the joint's zero. theta is
the ankle joint angle, the body relative to the foot; gravity acts on the body's angle from
the vertical, theta + phi, phi the ground slope in the plane (eq. (21): the
slope's equivalent load on the body is exactly G sin(theta + alpha)) plus any CoM offset
from the joint's zero. A fit of G sin(theta) plus a constant offset torque (the first form
of this identifier) approximates G sin(theta + phi) by its tangent at the hold's mean
angle theta0 and returns G cos(theta0 + phi) / cos(theta0): on the pilot slope the joint
angle is about 0.16 rad while the body is about 0.05 rad from the vertical, and G came out
1.1 % high from this alone. The sin / cos pair is exact whatever the slope, and needs no
measurement of it: the mean torque fixes G sin(theta0 + phi), the stiffness about it
G cos(theta0 + phi). A constant torque that is not gravity's (an amplifier offset) is then
taken as a part of B: it moves G by that torque times sin(theta0 + phi), the body's lean
from the vertical (hundredths of it).

The rate. The momentum rows need the rate at the window's ends; the bridge's filtered
velocity lags (it biased the rows by tens of per cent), so the rate is a mean of the rate
over a kernel, exactly: the centred difference of the angle over +-h samples is the mean of
the rate over those 2 h periods (a box), and the box mean of that over +-h again is its mean
over a triangle of +-2 h. The other columns are averaged the same way (each end of a window
is the kernel's mean of its integral: the same operation on the integral's integral), so
every row is an exact identity of the plant, whatever the kernel, and the kernel can be
long. It must be: the angle is an encoder's, quantised (the sagittal ankle, 28:1 behind a
2000 count motor encoder, resolves 0.11 mrad per joint), and the rate's quantisation noise
in the inertia column (errors in the variables) shrinks the inertia least squares finds; at
the excitation's frequency the inertia's term, I w^2 theta, is nearly collinear with
G theta, so G took up the deficit: with a +-5 sample box and 20 ms windows the sagittal G
was +1.5 to +5.8 % high on the mock (the frontal ankle, 66:1, +0.2 to +1.7 %), with the
mock's true angle instead of the encoder's -0.1 %. The noise falls as 1 / h and the
shrinking with its square, but a box's rate is still the difference of two quantised
samples, each off by up to half a step: where the angle turns and dwells in one step for
tens of ms, that error is the same for many rows. With a +-60 box (the third form) G was
-0.27 to +0.16 % off over 125 holds of the mock's pilot slope (the standard deviation
over seeds 0.06-0.11 % per mock); with the mock's true angle in the rate alone, 0.01-0.03
%. The triangle (the default, `rate_kernel`) takes the rate from the difference of two
means of 2 h samples each: with h = 60 the same holds were -0.15 to +0.07 % off (the
standard deviation over seeds 0.016 to 0.043 % per mock; with the true angle everywhere
-0.05 to -0.01 %, the box's -0.08 to -0.02 %). The Coulomb columns' rate (inside tanh,
where a long mean would blur the sign change) is the same kernel with its box of
+-`coulomb_rate_span` samples (5: a triangle of +-10).

The torque's delay. The torque sampled at t acts on the body later: the command goes to the
drives after the cycle that computed it and the D/A holds it for a period (on the lockstep
mock it acts over the second period after its sample: 1.5 ms after the sample's trapezoid).
A torque taken as acting at once is a row error of d times the change of the torque, and
the torque is the PD's, a function of theta: with the mock's true angle G was +0.21 %
(h = 20) to +0.83 % (h = 80) high with the commanded torque, +0.05 % and -0.13 % with the
torque the drives applied. The delay is fitted: one more column, the change of the torque's
mean over the window (the first-order term of a shift by d), then the torque is shifted by
the d found (by sample index, the torque held at its first and last samples beyond the hold)
and fitted again, until the shift left is below 10 us (at most `DELAY_ITERATIONS` refits).
The estimate reports d (`torque_delay_s`): the robot's command-to-drive delay, measured. A
delay beyond `MAX_TORQUE_DELAY_S` (20 ms) is no drive's: G is then not identified.

The friction's shape. The drives' Coulomb friction turns over near zero speed in a way the
hold cannot know beforehand (on the mock c tanh(w / 0.01)); a single tanh column of another
scale mistakes part of it for gravity, because the rate reverses where theta peaks (0.02
rad/s against the mock's 0.01: -0.12 % frontal). Two columns, tanh(w / 0.005) and
tanh(w / 0.04), let the fit find the shape as well as the size.

The rows are solved by least squares. The 95 % confidence half-widths come from the
residual variance and (X^T X)^-1 (G's by the delta method through hypot), the windows
taken as independent: they are not quite (neighbouring rows share samples of their
means), and the error is not all in the residual: over 350 plane-holds on the mock the
half-width covered it in 333 (every frontal one, 158 of the 175 sagittal, 110 of the 125 on
the pilot slope); Newey-West intervals of 4 and 8 rows' lag were no better, the misses
being the encoder's step where the angle turns (shared by the rows) and the friction's
rate kernel's bias (below 0.05 %). The figures are a guide, not a guarantee.

The CoP offset: in the still foot the ankle torque goes to the ground,
``F_z (p - p0) = k tau`` (k = +-1 by the plane's sign convention), so the CoP of each window
regressed on tau / F_z gives p0 (where the CoP sits with no ankle torque) and k.

What the hold can tell. With theta constant, sin(theta) and cos(theta) are constant
columns, and G cannot be told from the lean (the torque holding a leaning body is the same
for a heavy body at a small lean as for a light one at a larger lean). And the hold is a
closed loop: without a change of the PD's setpoint its torque is
``kp (theta0 - theta) - kd w``, a function of theta alone, so any motion (noise, a slow sag)
is fitted as well by the PD's own stiffness as by the plant's G; least squares then returns
about the PD stiffness with a small, meaningless interval (measured on the mock's pilot
slope: 20.0 N m/rad for a G of 5.3 N m). The estimate needs a setpoint excitation (the supervisor's
`hold_excitation_rad`); without one it is reported as not identified, whatever its interval.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from numbers import Real

import numpy as np

#: The rate scales of the Coulomb friction's columns, tanh(w / each), rad/s: two, so that the
#: fit finds the friction's shape near zero speed as well as its size.
COULOMB_SMOOTHING_RADPS = (0.005, 0.04)
#: The rate's kernels, each the box means of +-span samples it applies in turn: a box (the
#: centred difference), or a triangle of +-2 span (the box twice; the module docstring: why).
RATE_KERNEL_BOXES = {'box': 1, 'triangle': 2}
RATE_KERNELS = tuple(RATE_KERNEL_BOXES)
#: Refits with the torque shifted by the delay found so far, at most.
DELAY_ITERATIONS = 4
#: A refit's delay below this ends the iterations, s.
DELAY_TOLERANCE_S = 1e-5
#: A shift of the torque beyond this is not followed (the fit is then the first-order one), s.
MAX_SHIFT_S = 0.1
#: A torque delay beyond this is not a drive's: G is then not identified, s.
MAX_TORQUE_DELAY_S = 0.02
#: 95 % two-sided normal quantile.
Z95 = 1.959963984540054


@dataclass(frozen=True)
class HoldEstimate:
    """The estimate of one plane.

    Attributes:
        gravity_moment_nm: G = M g L, N m.
        gravity_moment_ci_nm: its 95 % half-width, N m.
        offset_torque_nm: -B = -G sin(phi), N m (the torque holding the body at theta = 0).
        offset_torque_ci_nm: its 95 % half-width.
        inertia_kgm2: I about the ankle, kg m^2.
        damping_nms_per_rad: b, N m s/rad.
        cop_offset_m: p0, the CoP with no ankle torque, m (nan without load).
        cop_offset_ci_m: its 95 % half-width, m.
        cop_torque_sign: k of the CoP regression (about +-1 when the torque and the CoP agree).
        windows: windows used.
        theta_span_rad: max - min of theta over the hold (the excitation).
        residual_rms_nms: RMS residual of the momentum rows, N m s.
        reason: '' when G is identified within the bound, else why not.
        gravity_lean_rad: phi, the lean of the gravity moment from the joint's zero,
            G sin(theta + phi): the ground slope in the plane plus any CoM offset, rad.
        gravity_lean_ci_rad: its 95 % half-width, rad.
        torque_delay_s: d, how long after its sample the commanded torque acts on the body
            (the command's transport to the drives plus the D/A's hold), s; nan when not
            fitted.
        torque_delay_ci_s: its 95 % half-width, s.
    """

    gravity_moment_nm: float
    gravity_moment_ci_nm: float
    offset_torque_nm: float
    offset_torque_ci_nm: float
    inertia_kgm2: float
    damping_nms_per_rad: float
    cop_offset_m: float
    cop_offset_ci_m: float
    cop_torque_sign: float
    windows: int
    theta_span_rad: float
    residual_rms_nms: float
    reason: str
    gravity_lean_rad: float = math.nan
    gravity_lean_ci_rad: float = math.nan
    torque_delay_s: float = math.nan
    torque_delay_ci_s: float = math.nan

    @property
    def identified(self) -> bool:
        """True when G is identified within the bound."""
        return not self.reason

    def as_dict(self) -> dict[str, float | int | str]:
        """Plain data (diagnostics, run_info)."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


class HoldIdentifier:
    """Collects one plane's samples during the hold; `estimate()` solves.

    `add` appends a sample (at most `max_samples` kept: the hold's first ones). `estimate`
    works on the whole hold, afterwards: the rate is the angle's mean rate over a kernel of
    +-`rate_span` samples, a box or (the default) a triangle of twice that (no filter lag,
    which would bias the momentum rows), every other column averaged over the same kernel
    (the module docstring: why, and why the kernel is long), the rows are windows of
    `window_s`.

    Args:
        window_s: length of one window, s.
        max_relative_ci: G is identified when its 95 % half-width is at most this fraction.
        min_windows: fewer windows give no estimate.
        max_samples: samples kept.
        rate_span: samples on each side of the rate's box (the centred difference of the
            angle; the triangle applies it twice) and of every other column's mean, at
            least 1.
        coulomb_rate_span: the same for the rate inside the Coulomb columns' tanh, at
            least 1.
        fit_torque_delay: fit the torque's delay d as one more parameter (a column of the
            change of the mean torque, then the torque shifted by d: the module docstring).
        coulomb_smoothing_radps: the rate scale of each Coulomb column, tanh(w / scale),
            rad/s: one or more, each > 0.
        rate_kernel: 'triangle' (the box of +-`rate_span` applied twice) or 'box' (once:
            the third form of the fit, for comparison).
    """

    def __init__(self, window_s: float = 0.06, max_relative_ci: float = 0.05,
                 min_windows: int = 10, max_samples: int = 60000, rate_span: int = 60,
                 coulomb_rate_span: int = 5, fit_torque_delay: bool = True,
                 coulomb_smoothing_radps: float | Iterable[float] = COULOMB_SMOOTHING_RADPS,
                 rate_kernel: str = 'triangle') -> None:
        if not (math.isfinite(window_s) and window_s > 0.0):
            msg = f'window_s must be > 0, got {window_s!r}'
            raise ValueError(msg)
        if not (math.isfinite(max_relative_ci) and max_relative_ci > 0.0):
            msg = f'max_relative_ci must be > 0, got {max_relative_ci!r}'
            raise ValueError(msg)
        for name, span in (('rate_span', rate_span), ('coulomb_rate_span', coulomb_rate_span)):
            if isinstance(span, bool) or not isinstance(span, int) or span < 1:
                msg = f'{name} must be an int >= 1, got {span!r}'
                raise ValueError(msg)
        self.window_s = float(window_s)
        self.max_relative_ci = float(max_relative_ci)
        self.min_windows = int(min_windows)
        self.max_samples = int(max_samples)
        self.rate_span = int(rate_span)
        self.coulomb_rate_span = int(coulomb_rate_span)
        scales = ((coulomb_smoothing_radps,) if isinstance(coulomb_smoothing_radps, Real)
                  else tuple(coulomb_smoothing_radps))
        if not scales or not all(isinstance(v, Real) and not isinstance(v, bool)
                                 and math.isfinite(v) and v > 0.0 for v in scales):
            msg = ('coulomb_smoothing_radps must be one or more rates > 0, got '
                   f'{coulomb_smoothing_radps!r}')
            raise ValueError(msg)
        if rate_kernel not in RATE_KERNELS:
            msg = f'rate_kernel must be one of {RATE_KERNELS}, got {rate_kernel!r}'
            raise ValueError(msg)
        self.rate_kernel = rate_kernel
        self.fit_torque_delay = bool(fit_torque_delay)
        self.coulomb_smoothing_radps = tuple(float(v) for v in scales)
        self.reset()

    def reset(self) -> None:
        """Forget every sample."""
        self._samples: list[tuple[float, float, float, float, float]] = []
        self._excitation = 0.0

    def add(self, t_s: float, theta_rad: float, omega_radps: float, torque_nm: float,
            cop_m: float = math.nan, force_z_n: float = math.nan,
            excitation_rad: float = 0.0) -> None:
        """One sample of the hold (a non-finite angle, torque or time is skipped).

        Args:
            t_s: the sample's time, s.
            theta_rad: the plane angle.
            omega_radps: its rate (filtered; not used: see the class docstring).
            torque_nm: the plane torque commanded.
            cop_m: the CoP along the plane, m (nan: none).
            force_z_n: the total vertical force, N.
            excitation_rad: the amplitude of the setpoint excitation (0: none).
        """
        del omega_radps
        if excitation_rad > self._excitation:
            self._excitation = excitation_rad
        if (len(self._samples) < self.max_samples and math.isfinite(t_s)
                and math.isfinite(theta_rad) and math.isfinite(torque_nm)):
            self._samples.append((t_s, theta_rad, torque_nm, cop_m, force_z_n))

    @staticmethod
    def warm_up() -> None:
        """Solve a small synthetic hold once (numpy's first least squares is slow)."""
        # short spans, so that 200 samples make windows enough to solve (and refit)
        ident = HoldIdentifier(min_windows=2, rate_span=5, window_s=0.02)
        for k in range(200):
            x = 1e-3 * k
            ident.add(x, 0.01 * math.sin(30.0 * x), 0.0, 0.1 * math.cos(20.0 * x), 0.0, 40.0,
                      0.01)
        ident.estimate()

    @property
    def samples(self) -> int:
        """Samples collected."""
        return len(self._samples)

    def estimate(self) -> HoldEstimate:
        """Solve the hold so far (never raises: `reason` says what is missing)."""
        nan = math.nan
        a = np.asarray(self._samples, dtype=float).reshape(-1, 5)
        spanned = float(a[:, 1].max() - a[:, 1].min()) if len(a) else 0.0
        made = _Rows(self, a)
        rows, cop_rows = made.at()
        n = len(rows)
        if n < self.min_windows:
            return HoldEstimate(nan, nan, nan, nan, nan, nan, nan, nan, nan, n, spanned, nan,
                                f'{n} windows of {self.window_s * 1e3:g} ms (at least '
                                f'{self.min_windows} needed): the hold is too short')
        g, cov, rms = _least_squares_cov(rows[:, :-1], rows[:, -1])
        delay = delay_half = nan
        if self.fit_torque_delay:
            # the delay's column is the first-order term of the shift: shift the torque by
            # what it found and fit again, until what is left of the delay is small
            delay = 0.0
            for _ in range(DELAY_ITERATIONS):
                step_s = float(g[-1])
                if not (math.isfinite(step_s) and math.isfinite(cov[-1, -1])
                        and abs(delay + step_s) <= MAX_SHIFT_S):
                    break
                delay += step_s
                rows, cop_rows = made.at(delay)
                g, cov, rms = _least_squares_cov(rows[:, :-1], rows[:, -1])
                if abs(float(g[-1])) < DELAY_TOLERANCE_S:
                    break
            var = float(cov[-1, -1])
            if math.isfinite(var):
                delay += float(g[-1])
                delay_half = Z95 * math.sqrt(max(0.0, var))
            else:
                delay = nan
        p0 = p0_ci = k = nan
        if len(cop_rows) >= 3:
            xc = np.column_stack([np.ones(len(cop_rows)), cop_rows[:, 0]])
            pc, pci, _ = _least_squares(xc, cop_rows[:, 1])
            p0, p0_ci, k = float(pc[0]), float(pci[0]), float(pc[1])
        # the gravity moment A sin + B cos = G sin(theta + phi); the delta method for G, phi
        a_sin, b_cos = float(g[1]), float(g[2])
        big = math.hypot(a_sin, b_cos)
        lean = math.atan2(b_cos, a_sin)
        half = lean_half = offset_half = nan
        if big > 0.0 and np.isfinite(cov).all():
            ab = cov[1:3, 1:3]
            grad_g = np.array([a_sin, b_cos]) / big
            grad_lean = np.array([-b_cos, a_sin]) / big ** 2
            half = Z95 * math.sqrt(max(0.0, float(grad_g @ ab @ grad_g)))
            lean_half = Z95 * math.sqrt(max(0.0, float(grad_lean @ ab @ grad_lean)))
            offset_half = Z95 * math.sqrt(max(0.0, float(ab[1, 1])))
        reason = ''
        if not self._excitation:
            reason = (f'not identifiable without a setpoint excitation (hold_excitation_rad '
                      f'0): the PD hold\'s torque is a function of theta alone, the fit '
                      f'({big:.4g} N m) is the PD stiffness rather than G (theta spanned '
                      f'{spanned:.3g} rad)')
        elif not (math.isfinite(big) and math.isfinite(half)):
            reason = (f'G not identifiable: theta spanned {spanned:.3g} rad over the hold '
                      '(one still posture: sin(theta) and cos(theta) are constant columns, '
                      'G cannot be told from the lean)')
        elif big <= 0.0 or half > self.max_relative_ci * abs(big):
            rel = half / abs(big) if big else math.inf
            reason = (f'G = {big:.4g} +/- {half:.3g} N m (95 %, {rel:.1%} > '
                      f'{self.max_relative_ci:.0%}): the excitation is too weak (theta spanned '
                      f'{spanned:.3g} rad over the hold)')
        elif abs(delay) > MAX_TORQUE_DELAY_S:  # nan (not fitted) passes
            reason = (f'the torque\'s delay came out {delay * 1e3:.3g} ms, beyond '
                      f'{MAX_TORQUE_DELAY_S * 1e3:g} ms: not a drive\'s delay (the torque '
                      'samples and the angle are not of the same instants?); G is not used')
        return HoldEstimate(big, half, -b_cos, offset_half, float(g[0]), float(g[3]),
                            p0, p0_ci, k, n, spanned, rms, reason, lean, lean_half, delay,
                            delay_half)

class _Rows:
    """One hold's momentum and CoP rows: what the torque's delay does not change made once.

    Momentum rows: dw, -int sin, -int cos, dtheta, int tanh(w / w_k) per scale, the change
    of the torque's mean (with the delay fitted) | int tau. Each end of a momentum row is the
    mean over the rate's kernel (the rate: the mean rate of the angle; every other column:
    the same of its integral's integral, the mean of its integral over the kernel). The CoP
    rows (tau/F_z | p) are the window means. Windows of a whole number of samples
    (`window_s` at the median sample period), vectorised: about 1 ms for a hold of 2000
    samples, and a fraction of that for each refit with the torque shifted (`at`), which
    makes the torque's columns only.

    Args:
        ident: the identifier (its spans, window, friction scales, delay option).
        a: the samples, (t, theta, tau, cop, F_z) rows.
    """

    def __init__(self, ident: HoldIdentifier, a: np.ndarray) -> None:
        h = self.h = ident.rate_span
        self.boxes = RATE_KERNEL_BOXES[ident.rate_kernel]  # box means applied in turn
        reach = self.reach = self.boxes * h  # samples of a mean on each side
        self.fit_torque_delay = ident.fit_torque_delay
        self.cols = 5 + len(ident.coulomb_smoothing_radps) + ident.fit_torque_delay
        self.n = len(a)
        self.i = self.j = np.zeros(0, dtype=int)
        if len(a) < 2 * reach + 3:
            return
        t, th, tau, cop, fz = a.T
        dt = np.diff(t)
        period = float(np.median(dt))
        if not period > 0.0:
            return
        self.t, self.tau, self.dt, self.period = t, tau, dt, period
        # the gaps so far at each sample: a sample period outside (0, 0.1) s (a clock
        # stepping back or stalling, a lost stretch); a mean across one is not made, and a
        # window with one within its means' samples (and the shifted torque's) is dropped
        self.bad = np.concatenate([[0], np.cumsum((dt <= 0.0) | (dt >= 0.1))])
        step = max(1, round(ident.window_s / period))
        mean_rate, integral = self._mean_rate, self._integral

        def mean_of_integral(v: np.ndarray) -> np.ndarray:
            return mean_rate(integral(integral(v)), h)

        w = mean_rate(th, h)
        hc = min(ident.coulomb_rate_span, (len(a) - 1) // (2 * self.boxes))
        w_c = np.nan_to_num(mean_rate(th, hc))
        m_sin, m_cos = (mean_of_integral(v) for v in (np.sin(th), np.cos(th)))
        m_sgn = [mean_of_integral(np.tanh(w_c / s)) for s in ident.coulomb_smoothing_radps]
        m_th = mean_rate(integral(th), h)  # the mean of theta itself (the damping's column)
        self.i_tau = integral(tau)
        edges = np.arange(reach, len(a) - reach, step)
        i, j = self.i, self.j = edges[:-1], edges[1:]
        self.base = np.column_stack([w[j] - w[i], -(m_sin[j] - m_sin[i]),
                                     -(m_cos[j] - m_cos[i]), m_th[j] - m_th[i],
                                     *(m[j] - m[i] for m in m_sgn)])
        ok = np.isfinite(cop) & np.isfinite(fz) & (fz > 1.0)
        u = np.where(ok, tau / np.where(ok, fz, 1.0), 0.0)
        p = np.where(ok, cop, 0.0)
        cu, cp, cn = (np.concatenate([[0.0], np.cumsum(v)]) for v in (u, p, ok.astype(float)))
        self.cop_n = cn[j] - cn[i]
        self.cop_u, self.cop_p = cu[j] - cu[i], cp[j] - cp[i]

    def _centred(self, v: np.ndarray, span: int) -> np.ndarray:
        """The centred difference of `v` over +-`span` samples.

        nan within `span` of the ends, and where a gap in the clock is within its samples
        (its time span may be zero there: the windows there are dropped, `at`).
        """
        t, bad = self.t, self.bad
        out = np.full(len(v), np.nan)
        across = bad[2 * span:] != bad[:-2 * span]
        with np.errstate(divide='ignore', invalid='ignore'):
            out[span:-span] = np.where(across, np.nan, (v[2 * span:] - v[:-2 * span])
                                       / (t[2 * span:] - t[:-2 * span]))
        return out

    def _mean_rate(self, v: np.ndarray, span: int) -> np.ndarray:
        """The mean of `v`'s rate of change over the rate kernel of +-`span` samples.

        The box: the centred difference over +-`span`. The triangle: the box mean of that
        over +-`span` again (a triangle of +-2 `span` samples). nan within the kernel's
        reach of the ends.
        """
        out = self._centred(v, span)
        for _ in range(1, self.boxes):  # the box mean of the last mean, over +-span again
            # a mean not made (the ends, a gap in the clock) is integrated as 0, and each box
            # it is in is nan: it stays local instead of spoiling the integral's rest
            missing = ~np.isfinite(out)
            box = self._centred(self._integral(np.where(missing, 0.0, out)), span)
            hits = np.concatenate([[0], np.cumsum(missing)])
            box[span:-span][hits[2 * span + 1:] > hits[:-2 * span - 1]] = np.nan
            out = box
        return out

    def _integral(self, v: np.ndarray) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * self.dt)])

    def at(self, delay_s: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """The rows with the torque shifted by `delay_s` (it acts that much later)."""
        if not len(self.i):
            return np.zeros((0, self.cols)), np.zeros((0, 2))
        h, n, tau, period = self.h, self.n, self.tau, self.period
        i_tau = self.i_tau
        shift = delay_s / period  # samples
        if shift:  # the torque acting at t is the one sampled at t - delay_s
            # by sample index (not time: a clock stepping back would wreck an interpolation
            # in time; the windows across such a gap are dropped below), the torque held at
            # its first and last samples beyond the hold
            k = np.arange(n) - shift
            i_tau = np.interp(k, np.arange(n), i_tau)
            i_tau += (np.minimum(k, 0.0) * tau[0]
                      + np.maximum(k - (n - 1), 0.0) * tau[-1]) * period
        m_tau = self._mean_rate(self._integral(i_tau), h)
        shift_reach = math.ceil(abs(shift)) + 1  # the shifted torque's samples
        lo = np.maximum(self.i - self.reach - shift_reach, 0)
        hi = np.minimum(self.j + self.reach + shift_reach, n - 1)
        keep = self.bad[hi] == self.bad[lo]
        i, j = self.i[keep], self.j[keep]
        columns = [self.base[keep]]
        if self.fit_torque_delay:  # the change of the torque's mean: its delay's column
            m_tau_now = self._mean_rate(i_tau, h)
            columns.append((m_tau_now[j] - m_tau_now[i])[:, None])
        rows = np.column_stack([*columns, m_tau[j] - m_tau[i]])
        cop_n = self.cop_n[keep]
        has = cop_n > 0
        cop_rows = np.column_stack([self.cop_u[keep][has] / cop_n[has],
                                    self.cop_p[keep][has] / cop_n[has]])
        return rows, cop_rows


def _least_squares_cov(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Solution, its covariance (nan where not identifiable) and RMS residual."""
    n, m = x.shape
    norms = np.linalg.norm(x, axis=0)
    norms[norms == 0.0] = 1.0
    xs = x / norms
    sol, _res, rank, sv = np.linalg.lstsq(xs, y, rcond=None)
    resid = y - xs @ sol
    rms = float(np.sqrt(np.mean(resid ** 2)))
    sol = sol / norms
    if rank < m or n <= m or sv[-1] <= 1e-9 * sv[0]:
        return sol, np.full((m, m), math.nan), rms
    sigma2 = float(resid @ resid) / (n - m)
    cov = sigma2 * np.linalg.inv(xs.T @ xs) / np.outer(norms, norms)
    return sol, cov, rms


def _least_squares(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Solution, 95 % half-widths (nan where not identifiable) and RMS residual."""
    sol, cov, rms = _least_squares_cov(x, y)
    return sol, Z95 * np.sqrt(np.diag(cov)), rms


def excitation_rad(amplitude_rad: float, held_s: float, hold_s: float) -> float:
    """The setpoint excitation of the hold at `held_s` into a hold of `hold_s`, rad.

    Two periods of a sine over the hold; the first at full amplitude, the second faded
    linearly to zero at the hold's end, so the setpoint and its rate both reach zero when
    the law takes over: the body is handed over still, not swinging at the excitation's
    peak rate (a swing the paper's gains cannot always absorb: on the pilot slope the
    x1.2 CoM-height mock, linearly unstable with these gains, rocked into a fall 1.2 s
    after an unfaded sine ended).

    Args:
        amplitude_rad: the peak shift of the setpoint, rad (0: none).
        held_s: time since the hold started, s.
        hold_s: the hold's duration, s.

    Returns:
        The shift of the ankle setpoint, rad (0 outside [0, hold_s]).
    """
    if not amplitude_rad or not 0.0 <= held_s <= hold_s or hold_s <= 0.0:
        return 0.0
    phase = held_s / hold_s
    fade = min(1.0, 2.0 * (1.0 - phase))
    return amplitude_rad * fade * math.sin(4.0 * math.pi * phase)
