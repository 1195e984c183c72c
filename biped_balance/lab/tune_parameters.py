"""The tuned gains as the balance node's parameters: names, the nodes' own checks, the YAML file."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final

import yaml

from balance_controller.control_law import BalanceLaw, LawKind
from balance_controller.supervisor import (
    PAPER_PILOT_LAW,  # noqa: F401 (the shipped default law, for the tools' callers)
    PLANES,
    BalanceSupervisor,
    SupervisorConfig,
)
from balance_controller.supervisor.gains import (
    apply_gains,
)
from balance_controller.supervisor.parameters import (
    GAIN_PARAMETERS,
    MODEL_PARAMETERS,
    range_refusal,
)
from biped_common.model import PlaneParams

#: The node whose parameters the file sets (the composed suite's and the distributed graph's
#: balance node), keyed to apply in any namespace.
NODE_KEY: Final[str] = '/**/balance'


def parameters_of(laws: Mapping[str, BalanceLaw], model: Mapping[str, PlaneParams]
                  ) -> dict[str, Any]:
    """The balance node's parameters of the laws and the model (declared names, types)."""
    out: dict[str, Any] = {}
    for plane in PLANES:
        law = laws[plane]
        out[f'{plane}.law'] = str(law.kind.value)
        for field in GAIN_PARAMETERS:
            out[f'{plane}.{field}'] = float(getattr(law, field))
    for plane in PLANES:
        for field in MODEL_PARAMETERS:
            out[f'{plane}.{field}'] = float(getattr(model[plane], field))
    return out


def node_refusal(parameters: Mapping[str, Any]) -> str | None:
    """Why the balance node would refuse these parameters, or None if it loads them.

    The node's own checks, in its order: each value within its declared range (rcl refuses
    it at start-up, ``ros2 param set`` at run time), then `SupervisorConfig` of the laws and
    the model (the node's start-up: values, setpoints, Routh-Hurwitz with the drives'
    damping, the 1 kHz sampling), then the gains applied by `apply_gains` to a supervisor
    on that model, as the parameter callback of ``ros2 param set`` does.

    Args:
        parameters: `parameters_of` output (the other balance parameters at their
            defaults).
    """
    for name, value in parameters.items():
        if name.endswith('.law'):
            continue
        reason = range_refusal(name, float(value))
        if reason is not None:
            return reason
    laws, model = {}, {}
    for plane in PLANES:
        try:
            laws[plane] = BalanceLaw(kind=LawKind(parameters[f'{plane}.law']), **{
                f: parameters[f'{plane}.{f}'] for f in GAIN_PARAMETERS})
            model[plane] = PlaneParams(**{f: parameters[f'{plane}.{f}']
                                          for f in MODEL_PARAMETERS})
        except (TypeError, ValueError) as exc:
            return f'{plane}: {exc}'
    kwargs = {f'{p}_params': model[p] for p in PLANES}
    try:
        SupervisorConfig(**{f'{p}_law': laws[p] for p in PLANES}, **kwargs)
    except ValueError as exc:
        return str(exc)
    # run time: `ros2 param set` of these gains on a node of that configuration (its
    # parameter callback's `apply_gains`: the supervisor's `set_gains` validation)
    base = SupervisorConfig(**{f'{p}_law': laws[p] for p in PLANES}, **kwargs)
    supervisor = BalanceSupervisor(base)
    changes = {p: {f: float(getattr(laws[p], f)) for f in GAIN_PARAMETERS} for p in PLANES}
    return apply_gains(supervisor, changes)


def parameters_yaml(parameters: Mapping[str, Any], header: str) -> str:
    """The ROS 2 parameters YAML text of the balance node's parameters.

    Floats are written with Python's shortest round-trip repr (always with a '.' or an
    exponent, so rcl reads a double), so the node reads back exactly these values.
    """
    lines = [f'# {line}'.rstrip() for line in header.splitlines()]
    lines += [f'{NODE_KEY}:', '  ros__parameters:']
    for name, value in parameters.items():
        if isinstance(value, float):
            text = repr(value)
            if not any(c in text for c in '.e') and math.isfinite(value):
                text += '.0'
        else:
            text = str(value)
        lines.append(f'    {name}: {text}')
    return '\n'.join(lines) + '\n'


def read_parameters(path: str | Path) -> dict[str, Any]:
    """The balance node's parameters of a parameters YAML (`parameters_yaml`'s layout)."""
    data = yaml.safe_load(Path(path).read_text(encoding='utf8'))
    return dict(data[NODE_KEY]['ros__parameters'])


def write_parameters(path: Path, text: str) -> None:
    """Write the file atomically (a temporary beside it, then renamed)."""
    tmp = path.with_name(f'.{path.name}.tmp')
    tmp.write_text(text, encoding='utf8')
    tmp.replace(path)
