"""What Figs. 4-9 run: the curves, the figure specs, the contact models and the Fig. 9 law."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace

from balance_controller.analysis import Load, pole_placement_gains
from balance_controller.control_law.laws import BalanceLaw
from biped_common.model.loads import PiecewiseLinearProfile, constant_profile, ramp_profile
from biped_common.model.params import PlaneParams

#: Fig. 9 ("about 0.6 s settling without inverse response"): law (2) with the gains that
#: put all three roots of (25) at -FIG9_POLE_RADPS (linearised at alpha = 0.1). The
#: response of theta to the slope is (l s - K_f) / (25): a triple real pole gives no
#: overshoot, and the zero at K_f / l (~56 rad/s here) leaves an inverse response of
#: under 0.5 % of the step. 13 rad/s gives a 2 % settling time of about 0.6 s.
FIG9_POLE_RADPS = 13.0


#: The slope onset of Figs. 7 and 8 (F_H goes negative "around 1.1 s" for alpha = 0.25).
STEP_ONSET_S = 1.0


#: The contact models every curve is run under: the paper's reproduction first.
CONTACT_MODELS = ('bilateral', 'unilateral')


#: Paper figure number per figure file stem (for titles).
PAPER_FIGURE = {f'fig{n}': f'Fig. {n}' for n in range(4, 10)}


@dataclass(frozen=True)
class Curve:
    """One run of a figure.

    Attributes:
        label: legend label.
        law: the balance law.
        slope: slope angle profile, rad.
        params: model parameters.
    """

    label: str
    law: BalanceLaw
    slope: PiecewiseLinearProfile
    params: PlaneParams = field(default_factory=PlaneParams)


@dataclass(frozen=True)
class FigureSpec:
    """A figure: its runs and what to plot.

    Attributes:
        name: file stem, e.g. 'fig4'.
        title: what the paper's figure shows.
        curves: the runs.
        panels: series plotted, one panel each ('theta', 'tau', 'heel', 'toe', 'forces',
            'slope').
        duration_s: run length.
        ylims: panel -> (low, high) y-axis limits where a diverging curve would squash the
            others (the axes are then clipped; the numbers are in the summary).
    """

    name: str
    title: str
    curves: tuple[Curve, ...]
    panels: tuple[str, ...]
    duration_s: float = 15.0
    ylims: Mapping[str, tuple[float, float]] = field(default_factory=dict)


def fig9_law(params: PlaneParams | None = None, alpha_rad: float = 0.1) -> BalanceLaw:
    """Return law (2) with the Fig. 9 gains for a model (triple root at -FIG9_POLE_RADPS).

    Args:
        params: model parameters (default PlaneParams()).
        alpha_rad: slope of the linearisation point.

    Returns:
        The law.
    """
    p = PlaneParams() if params is None else params
    pole = -FIG9_POLE_RADPS
    gains = pole_placement_gains(p, Load(ground_tilt_rad=alpha_rad), (pole, pole, pole))
    return BalanceLaw(kind='gc', kd=gains.kd, kp=gains.kp, kf=gains.kf)


def figure_specs(params: PlaneParams | None = None) -> tuple[FigureSpec, ...]:
    """Return the runs of Figs. 4-9 on the given model (default: Table 1 + default I, m).

    Args:
        params: model parameters.

    Returns:
        The six figure specs.
    """
    p = PlaneParams() if params is None else params
    alpha = 0.1
    on = constant_profile(alpha)
    fig4 = tuple(
        Curve(f'Kf={kf:g}', BalanceLaw(kind='gc', kf=kf), on, p)
        for kf in (0.0, 0.025, 0.075, 0.15, 0.3)
    )
    fig5 = tuple(
        Curve(f'Kf={kf:g}', BalanceLaw(kind='no-gc', kf=kf), on, p)
        for kf in (0.005, 0.01, 0.025, 0.05)
    )
    fig6 = tuple(
        Curve(f'dalpha={da:g}', BalanceLaw(kind='gc', dalpha_rad=da), on, p)
        for da in (-0.15, -0.1, -0.05, 0.0, 0.05, 0.1)
    )
    fig7 = tuple(
        Curve(f'alpha={a:g}', BalanceLaw(kind='gc'), ramp_profile(a, STEP_ONSET_S, 0.0), p)
        for a in (0.1, 0.15, 0.2, 0.25)
    )
    fig8 = tuple(
        Curve(f'dT={dt:g}s', BalanceLaw(kind='gc'), ramp_profile(0.3, STEP_ONSET_S, dt), p)
        for dt in (0.0, 0.5, 1.0, 1.5, 2.0, 3.0)
    )
    fast = fig9_law(p, alpha)
    fig9 = (
        Curve('Table 1 gains', BalanceLaw(kind='gc'), on, p),
        Curve(f'Kd={fast.kd:.3g} Kp={fast.kp:.3g} Kf={fast.kf:.3g}', fast, on, p),
    )
    return (
        FigureSpec('fig4', 'Effect of GRF feedback: law (2), alpha = 0.1 rad, K_f swept',
                   fig4, ('theta', 'tau', 'heel', 'toe'),
                   ylims={'theta': (-0.7, 0.5), 'tau': (-4.0, 4.0), 'heel': (-20.0, 60.0),
                          'toe': (-20.0, 60.0)}),
        FigureSpec('fig5', 'Removal of gravity compensation: law (1), alpha = 0.1 rad, '
                   'K_f swept', fig5, ('theta', 'heel')),
        FigureSpec('fig6', 'Robustness to the compensation error dalpha: law (22), '
                   'alpha = 0.1 rad', fig6, ('theta',)),
        FigureSpec('fig7', 'Steps of the slope alpha at t = 1 s: law (2)', fig7,
                   ('theta', 'heel')),
        FigureSpec('fig8', 'Ramps of the slope to 0.3 rad over dT from t = 1 s: law (2)',
                   fig8, ('slope', 'theta', 'heel')),
        FigureSpec('fig9', 'Faster response: law (2), roots of (25) at -13 rad/s, '
                   'alpha = 0.1 rad', fig9, ('theta', 'heel', 'toe'), duration_s=5.0),
    )


def with_contact(curve: Curve, contact_model: str) -> Curve:
    """Return the curve with its model switched to one contact model.

    Args:
        curve: the run.
        contact_model: 'bilateral' (edges never lift) or 'unilateral' (edges lift, the
            robot can fall).

    Returns:
        A copy of the curve whose params have `bilateral_contact` set accordingly.

    Raises:
        ValueError: unknown contact model.
    """
    if contact_model not in CONTACT_MODELS:
        msg = f'contact_model must be one of {CONTACT_MODELS}, got {contact_model!r}'
        raise ValueError(msg)
    bilateral = contact_model == 'bilateral'
    return replace(curve, params=replace(curve.params, bilateral_contact=bilateral))
