"""Gains for a robot model, checked as the nodes check them, written as a parameters YAML.

Per plane: the design (the paper's LQR of Sec. 4.3, or pole placement for a settling time)
on the plane's linearised loop without the drives' damping, the law's K_d = the design's
minus that damping (the supervisor adds it back in its check), K_f in the law's units. The
result is analysed by `analyze_law` (Routh-Hurwitz, gain margin), checked by the nodes' own
validation (declared ranges, `SupervisorConfig` at start-up, `apply_gains` as ``ros2 param
set`` does) and written as the balance node's ``/**/balance:`` parameters (that file and
the nodes' checks: `tune_parameters`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import yaml

from balance_controller.analysis import Load, analyze_law, loop_from_law, lqr_gains
from balance_controller.analysis.stability import pole_placement_gains
from balance_controller.control_law import BalanceLaw, LawKind
from balance_controller.supervisor import (
    DEFAULT_PLANT_DAMPING_NMS_PER_RAD,
    PAPER_PILOT_LAW,  # noqa: F401 (the shipped default law, for the tools' callers)
    PLANES,
)
from balance_controller.supervisor.gains import (
    MAX_MODE_TIMES_PERIOD,
    sampling_refusal,
    stability_refusal,
)
from balance_controller.supervisor.parameters import (
    MODEL_PARAMETERS,
    range_refusal,
)

# the parameters file and its checks (re-exported: the tools and tests name them from here)
from biped_balance.lab.tune_parameters import NODE_KEY as NODE_KEY
from biped_balance.lab.tune_parameters import node_refusal as node_refusal
from biped_balance.lab.tune_parameters import parameters_of as parameters_of
from biped_balance.lab.tune_parameters import parameters_yaml as parameters_yaml
from biped_balance.lab.tune_parameters import read_parameters as read_parameters
from biped_balance.lab.tune_parameters import write_parameters as write_parameters
from biped_common.model import PlaneParams

#: The design methods.
METHODS: Final[tuple[str, str]] = ('lqr', 'poles')

#: The laws a design can be written for (law (20) in CoP units; law (2) in force units).
TUNE_LAWS: Final[tuple[str, str]] = ('gc-cop', 'gc')

#: The loop period the supervisor's sampling check assumes, s (SupervisorConfig's default).
CONTROL_PERIOD_S: Final[float] = 0.001

#: The pole placement's default damping ratio of the dominant pair and the third pole's
#: distance, as a multiple of the pair's real part.
DEFAULT_DAMPING_RATIO: Final[float] = 0.8
DEFAULT_THIRD_POLE_FACTOR: Final[float] = 3.0


class TuneError(ValueError):
    """The design or its result is refused; `option` names what the user should change."""

    def __init__(self, option: str, reason: str) -> None:
        super().__init__(reason)
        self.option = option


@dataclass(frozen=True)
class PlaneDesign:
    """One plane's designed law and its analysis.

    Attributes:
        plane: 'sagittal' or 'frontal'.
        law: the law the node runs (K_d without the drives' damping, K_f in its units).
        design: what the method asked for, force units, the drives' damping included
            (kd_total, kp, kf_force, and the poles or the weights).
        analysis: `analyze_law` of the law with the damping added to K_d, flat ground
            (what `biped-balance analyze` prints): Routh-Hurwitz, eigenvalues, gain margin.
        fastest_mode_radps: |lambda| of the fastest closed-loop mode, rad/s.
        supervisor: None if the supervisor accepts the law, else its reason.
    """

    plane: str
    law: BalanceLaw
    design: dict[str, Any]
    analysis: dict[str, Any]
    fastest_mode_radps: float
    supervisor: str | None

    @property
    def mode_times_period(self) -> float:
        """|lambda| T at the 1 kHz loop (the sampling check's figure)."""
        return self.fastest_mode_radps * CONTROL_PERIOD_S


# -- the model ------------------------------------------------------------------------------


def shipped_model() -> dict[str, PlaneParams]:
    """The shipped robot's model per plane: the mock robot's (config/balance.yaml's values)."""
    from biped_balance.lockstep.scenarios import RunSpec
    from biped_balance.loop import mock_plane_params

    return mock_plane_params(RunSpec('tune'))


def load_model(path: str | Path) -> dict[str, PlaneParams]:
    """A robot model from a YAML file; fields not given keep the shipped model's.

    Two layouts: a balance parameters file (``/**/balance: ros__parameters:`` with
    ``sagittal.body_mass_kg`` ...; config/balance.yaml), or ``{sagittal: {body_mass_kg:
    ...}, frontal: {...}}``. Other parameters in a parameters file are ignored; an unknown
    model field is refused.

    Raises:
        TuneError: unreadable, not a mapping, an unknown field or a bad value.
    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding='utf8'))
    except OSError as exc:
        raise TuneError('--model-file', f'cannot read {path}: {exc.strerror or exc}') from None
    except yaml.YAMLError as exc:
        first = str(exc).splitlines()[0]
        raise TuneError('--model-file', f'{path} is not YAML: {first}') from None
    if not isinstance(data, dict):
        raise TuneError('--model-file', f'{path}: expected a mapping, got {type(data).__name__}')
    values: dict[str, dict[str, Any]] = {p: {} for p in PLANES}
    ros = [v for k, v in data.items() if isinstance(v, dict) and 'ros__parameters' in v
           and str(k).rstrip('/').rsplit('/', 1)[-1] == 'balance']
    if ros:
        for name, value in (ros[0]['ros__parameters'] or {}).items():
            plane, _, field = str(name).partition('.')
            if plane in PLANES and field in MODEL_PARAMETERS:
                values[plane][field] = value
    else:
        for plane, fields in data.items():
            if plane not in PLANES or not isinstance(fields, dict):
                msg = (f'{path}: expected the keys sagittal and frontal (each a mapping of '
                       f'model fields) or a balance parameters file, got {plane!r}')
                raise TuneError('--model-file', msg)
            for field, value in fields.items():
                if field not in MODEL_PARAMETERS:
                    msg = (f'{path}: {plane}.{field} is not a model field (known: '
                           f'{", ".join(MODEL_PARAMETERS)})')
                    raise TuneError('--model-file', msg)
                values[plane][field] = value
    if not any(values.values()):
        raise TuneError('--model-file', f'{path}: no model field found')
    base = shipped_model()
    out = {}
    for plane in PLANES:
        for field, value in values[plane].items():
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                msg = f'{path}: {plane}.{field} must be a number, got {value!r}'
                raise TuneError('--model-file', msg)
            reason = range_refusal(f'{plane}.{field}', float(value))
            if reason is not None:
                raise TuneError('--model-file', f'{path}: {reason}')
        try:
            out[plane] = dataclasses.replace(
                base[plane], **{k: float(v) for k, v in values[plane].items()})
        except ValueError as exc:
            raise TuneError('--model-file', f'{path}: {plane}: {exc}') from None
    return out


# -- the design -----------------------------------------------------------------------------


def settling_poles(settling_time_s: float, damping_ratio: float = DEFAULT_DAMPING_RATIO,
                   third_pole_factor: float = DEFAULT_THIRD_POLE_FACTOR
                   ) -> tuple[complex, complex, complex]:
    """Three closed-loop poles for a 2 % settling time.

    The dominant pair at real part ``-4 / T_s`` (the 2 % envelope ``exp(-sigma t)`` at
    T_s) with damping ratio `damping_ratio`; the third pole `third_pole_factor` times
    further left.

    Raises:
        ValueError: a non-positive time, a ratio outside (0, 1], a factor < 1.
    """
    if not (math.isfinite(settling_time_s) and settling_time_s > 0.0):
        msg = f'settling_time_s must be > 0, got {settling_time_s!r}'
        raise ValueError(msg)
    if not 0.0 < damping_ratio <= 1.0:
        msg = f'damping_ratio must be in (0, 1], got {damping_ratio!r}'
        raise ValueError(msg)
    if not third_pole_factor >= 1.0:
        msg = f'third_pole_factor must be >= 1, got {third_pole_factor!r}'
        raise ValueError(msg)
    sigma = 4.0 / settling_time_s
    wd = sigma * math.tan(math.acos(damping_ratio))
    return (complex(-sigma, wd), complex(-sigma, -wd), complex(-third_pole_factor * sigma, 0.0))


def design_plane(plane: str, params: PlaneParams, *, method: str, law_kind: str = 'gc-cop',
                 damping_nms_per_rad: float = DEFAULT_PLANT_DAMPING_NMS_PER_RAD,
                 state_weights: tuple[float, float, float] = (1000.0, 1.0, 1.0),
                 input_weight: float = 30.0, settling_time_s: float = 1.0,
                 damping_ratio: float = DEFAULT_DAMPING_RATIO,
                 third_pole_factor: float = DEFAULT_THIRD_POLE_FACTOR) -> PlaneDesign:
    """Design one plane's law and analyse it as the supervisor does.

    Args:
        plane: 'sagittal' or 'frontal'.
        params: the plane's model (the ankle on the sole is assumed: the paper's
            linearisation).
        method: 'lqr' (weights) or 'poles' (settling time).
        law_kind: 'gc-cop' (law (20)) or 'gc' (law (2)).
        damping_nms_per_rad: the drives' viscous damping of the plane (in the plant, so
            subtracted from the designed K_d).
        state_weights: LQR P diagonal on (theta, dtheta, tau_f).
        input_weight: LQR Q.
        settling_time_s: pole placement's 2 % settling time.
        damping_ratio: pole placement's dominant pair damping ratio.
        third_pole_factor: pole placement's third pole, times the pair's real part.

    Raises:
        TuneError: the design asks for less damping than the drives have (K_d < 0), or
            the method fails on the model.
    """
    if method not in METHODS:
        raise TuneError('--method', f'unknown method {method!r} (known: {", ".join(METHODS)})')
    kind = LawKind(law_kind)
    flat = dataclasses.replace(params, ankle_height_m=0.0)
    load = Load()
    rho = 1.0 if kind.gravity_compensated else 0.0
    if method == 'lqr':
        try:
            res = lqr_gains(flat, load, rho, state_weights, input_weight)
        except (ValueError, ArithmeticError) as exc:
            raise TuneError('--state-weights, --input-weight',
                            f'{plane}: the LQR design failed: {exc}') from None
        kd_total, kp, kf_force = res.kd, res.kp, res.kf
        design: dict[str, Any] = {'method': 'lqr', 'state_weights': list(state_weights),
                                  'input_weight': input_weight}
        option = '--state-weights, --input-weight'
    else:
        try:
            poles = settling_poles(settling_time_s, damping_ratio, third_pole_factor)
        except ValueError as exc:
            raise TuneError('--settling-time', str(exc)) from None
        g = pole_placement_gains(flat, load, poles, rho)
        kd_total, kp, kf_force = g.kd, g.kp, g.kf
        design = {'method': 'poles', 'settling_time_s': settling_time_s,
                  'damping_ratio': damping_ratio, 'third_pole_factor': third_pole_factor,
                  'poles': [[p.real, p.imag] for p in poles]}
        option = '--settling-time'
    design |= {'kd_total': kd_total, 'kp': kp, 'kf_force': kf_force,
               'damping_nms_per_rad': damping_nms_per_rad}
    kd = kd_total - damping_nms_per_rad
    if kd < 0.0:
        msg = (f'{plane}: the design asks for K_d = {kd_total:.4g} N·m·s/rad in all, less '
               f"than the drives' own damping {damping_nms_per_rad:g}: K_d would be "
               f'{kd:.4g} < 0 (ask for a faster loop, or give --damping)')
        raise TuneError(option, msg)
    if kp < 0.0 or kf_force <= 0.0:
        msg = (f'{plane}: the design gives K_p = {kp:.4g}, K_f = {kf_force:.4g} (force '
               'units): the law needs both >= 0 and K_f > 0')
        raise TuneError(option, msg)
    scale = loop_from_law(BalanceLaw(kind=kind, kf=1.0), flat, load).integral_scale
    law = BalanceLaw(kind=kind, kd=kd, kp=kp, kf=kf_force / scale)
    damped = dataclasses.replace(law, kd=law.kd + damping_nms_per_rad)
    report = analyze_law(flat, damped, load)
    analysis = report.to_dict()
    fastest = max(math.hypot(re, im) for re, im in analysis['eigenvalues'])
    reason = (stability_refusal(plane, law, params, damping_nms_per_rad=damping_nms_per_rad)
              or sampling_refusal(plane, law, params, period_s=CONTROL_PERIOD_S,
                                  damping_nms_per_rad=damping_nms_per_rad))
    return PlaneDesign(plane, law, design, analysis, fastest, reason)


# -- the nodes' checks ----------------------------------------------------------------------


# -- the file -------------------------------------------------------------------------------


def header_text(designs: Mapping[str, PlaneDesign], model_source: str) -> str:
    """The file's comment: what wrote it, how, and the checks it passed."""
    first = designs[PLANES[0]].design
    how = (f"LQR, P = diag{tuple(first['state_weights'])}, Q = {first['input_weight']:g}"
           if first['method'] == 'lqr' else
           f"pole placement, 2 % settling {first['settling_time_s']:g} s, damping ratio "
           f"{first['damping_ratio']:g}")
    lines = [f'balance node parameters written by biped-balance tune '
             f'({time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())})',
             f'design: {how}; model: {model_source}; drives\' damping '
             f"{first['damping_nms_per_rad']:g} N·m·s/rad per plane",
             'load: balance_suite --ros-args --params-file FILE, or ros2 launch ... '
             'params_file:=FILE']
    for plane, d in designs.items():
        a = d.analysis
        lines.append(f'{plane}: Routh-Hurwitz {"stable" if a["routh_stable"] else "UNSTABLE"}, '
                     f'gain margin {a["gain_margin"]:.3g} decades, |lambda| T '
                     f'{d.mode_times_period:.3g} <= {MAX_MODE_TIMES_PERIOD:g}')
    return '\n'.join(lines)


# -- --simulate -----------------------------------------------------------------------------


def simulate_pilot(laws: Mapping[str, BalanceLaw], *, duration_s: float = 20.0,
                   settle_band_m: float = 0.005) -> dict[str, Any]:
    """The laws on the lockstep pilot slope: settling time and peak CoP after the change.

    The mock robot is the shipped one (its physics is not changed by a model file; the
    supervisor's model is the mock's too, so a model file's gains are checked on the mock).

    Returns:
        final_state, fault, peak_cop_x_m / peak_cop_y_m (signed, after the slope change),
        settling_time_x_s / _y_s (into |CoP| <= `settle_band_m`, from the slope change;
        None: not settled at the end), max_abs_cop_x_m (after the control switch),
        disturbance_s.
    """
    from biped_balance.lockstep.runner import COL, LockstepRunner
    from biped_balance.lockstep.scenarios import PlaneGains, builtin_scenario
    from biped_balance.report.metrics import peak_excursion, settling_time_s

    run = builtin_scenario('pilot-slope').runs[0]
    gains = {p: PlaneGains(str(laws[p].kind.value), laws[p].kd, laws[p].kp, laws[p].kf)
             for p in PLANES}
    run = dataclasses.replace(run, name='tune-pilot-slope', duration_s=duration_s,
                              sagittal=gains['sagittal'], frontal=gains['frontal'])
    result = LockstepRunner(run, stage_timing=False).run()
    series = result.series
    t = series[:, COL['t_s']]
    start = run.disturbance_time_s() or 0.0
    out: dict[str, Any] = {'final_state': result.summary['final_state'],
                           'fault': result.summary['fault'], 'disturbance_s': start,
                           'max_abs_cop_x_m': result.summary['max_abs_cop_x']}
    for axis in ('x', 'y'):
        x = series[:, COL[f'cop_{axis}_m']]
        peak = peak_excursion(t, x, start)
        out[f'peak_cop_{axis}_m'] = None if peak is None else peak[0]
        out[f'settling_time_{axis}_s'] = settling_time_s(t, x, start, settle_band_m)
    out['settle_band_m'] = settle_band_m
    return out
