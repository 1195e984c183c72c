"""The suite's Foxglove layout (config/foxglove_layout.json): what it names, and a rendering.

`layout_references` lists every topic and message field the layout's panels and user
scripts name; `check_layout` holds them to the topic table and the Jazzy message types;
`render_layout` draws the layout's plot panels from a bag with matplotlib (a rendering of
what Foxglove shows, for the docs; not Foxglove itself).

Usage: python -m biped_balance.lab.foxglove BAG OUT.png   (the rendering)
"""

from __future__ import annotations

import json
import math
import re
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

#: The layout shipped in config/.
LAYOUT_PATH: Final[Path] = Path(__file__).resolve().parents[2] / 'config' / 'foxglove_layout.json'

#: Topics of the layout's user scripts (outputs, not on the graph).
SCRIPT_PREFIX: Final[str] = '/studio_script/'

_PATH_RE = re.compile(r'^(/[A-Za-z0-9_/]+?)((?:\.[A-Za-z_][A-Za-z0-9_]*(?:\[\d+\])?)*)$')
_FIELD_RE = re.compile(r'\.([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?')


@dataclass(frozen=True)
class Reference:
    """One message path of the layout.

    Attributes:
        panel: the panel (or 'script:<name>') naming it.
        topic: the absolute topic.
        fields: the field names after the topic (array indexes dropped).
        indexes: the index of each field ([2] -> 2; None without).
    """

    panel: str
    topic: str
    fields: tuple[str, ...]
    indexes: tuple[int | None, ...]


def load_layout(path: str | Path = LAYOUT_PATH) -> dict[str, Any]:
    """The layout JSON."""
    return json.loads(Path(path).read_text(encoding='utf8'))


def parse_path(panel: str, value: str) -> Reference:
    """A Foxglove message path (`/joint_states.position[2]`) as a Reference.

    Raises:
        ValueError: not a topic followed by fields.
    """
    m = _PATH_RE.match(value)
    if m is None:
        msg = f'{panel}: {value!r} is not a message path (/topic.field[i]...)'
        raise ValueError(msg)
    fields = _FIELD_RE.findall(m.group(2))
    return Reference(panel, m.group(1), tuple(f for f, _ in fields),
                     tuple(int(i) if i else None for _, i in fields))


def script_parts(source: str) -> tuple[list[str], str, dict[str, str], list[str]]:
    """A user script's inputs, output topic, output type fields and `event.message` fields."""
    inputs = json.loads(re.search(r'export const inputs = (\[.*?\]);', source, re.S).group(1))
    output = re.search(r'export const output = "([^"]+)";', source).group(1)
    body = re.search(r'type Output = \{(.*?)\};', source, re.S).group(1)
    out_fields = dict(re.findall(r'(\w+): (\w+);', body))
    used = sorted(set(re.findall(r'event\.message\.([\w.]+)', source)))
    return inputs, output, out_fields, used


def layout_references(layout: dict[str, Any]) -> list[Reference]:
    """Every message path the panels and the user scripts name."""
    out = []
    for panel, cfg in layout['configById'].items():
        for p in cfg.get('paths', []):
            out.append(parse_path(panel, p['value']))
        for key in ('topicToRender', 'topicPath'):
            if key in cfg:
                out.append(parse_path(panel, cfg[key]))
    for node in layout.get('userNodes', {}).values():
        inputs, _, _, used = script_parts(node['sourceCode'])
        for topic in inputs:
            # each input's fields that the script reads (those its type has)
            out.append(Reference(f'script:{node["name"]}', topic, (), ()))
        for path in used:
            out.append(Reference(f'script:{node["name"]}', '', tuple(path.split('.')), ()))
    return out


def table_topics(readme: str) -> set[str]:
    """The topic names of the README's topic table (`mock/truth/*` kept as a pattern).

    The table under the header ``| topic | type | rate | content |``, to its end.

    Raises:
        ValueError: no such table.
    """
    lines = readme.splitlines()
    try:
        start = next(i for i, line in enumerate(lines)
                     if re.match(r'^\| topic \| type \| rate \| content \|', line))
    except StopIteration:
        msg = 'no topic table (| topic | type | rate | content |)'
        raise ValueError(msg) from None
    names: set[str] = set()
    for line in lines[start + 2:]:
        if not line.startswith('|'):
            break
        first = line.split('|')[1]
        names.update(re.findall(r'`([^`]+)`', first))
    return names


def _in_table(topic: str, table: set[str]) -> bool:
    rel = topic.lstrip('/')
    for name in table:
        if name.endswith('*') and rel.startswith(name[:-1]):
            return True
        if name.lstrip('/') == rel:
            return True
    return False


def field_type(store: Any, msgtype: str, fields: Iterable[str]) -> str:
    """The type a field path of `msgtype` ends on ('float64', a message type, ...).

    Raises:
        KeyError: a field that `msgtype` (or the type on the way) does not have.
    """
    current = msgtype
    for name in fields:
        _, defs = store.fielddefs[current]
        kinds = dict(defs)
        if name not in kinds:
            msg = f'{current} has no field {name!r} (fields: {", ".join(kinds)})'
            raise KeyError(msg)
        _, detail = kinds[name]
        # BASE: (type, size); NAME: msgtype; ARRAY/SEQUENCE: ((nodetype, detail), n)
        while isinstance(detail, tuple) and len(detail) == 2 and isinstance(detail[0], tuple):
            _, detail = detail[0]
        current = detail if isinstance(detail, str) else detail[0]
    return current


def check_layout(layout: dict[str, Any], readme: str) -> list[str]:
    """What of the layout is not in the topic table or the message types (empty: all is).

    Args:
        layout: the layout JSON.
        readme: the README text holding the topic table.
    """
    from biped_balance.report.bagio import typestore
    from biped_common.messages import TOPIC_BY_NAME

    store = typestore()
    table = table_topics(readme)
    types = {('/' + n.lstrip('/')): spec.msgtype for n, spec in TOPIC_BY_NAME.items()}
    scripts = {}
    problems = []
    for node in layout.get('userNodes', {}).values():
        inputs, output, out_fields, used = script_parts(node['sourceCode'])
        scripts[output] = (node['name'], inputs, out_fields, used)
    for ref in layout_references(layout):
        if not ref.topic:
            continue
        if ref.topic.startswith(SCRIPT_PREFIX):
            if ref.topic not in scripts:
                problems.append(f'{ref.panel}: {ref.topic}: no user script outputs it')
            elif len(ref.fields) != 1 or ref.fields[0] not in scripts[ref.topic][2]:
                problems.append(f'{ref.panel}: {ref.topic}.{".".join(ref.fields)}: not a '
                                f'field of the script\'s output {sorted(scripts[ref.topic][2])}')
            continue
        if not _in_table(ref.topic, table):
            problems.append(f'{ref.panel}: {ref.topic} is not in the topic table')
            continue
        if ref.topic not in types:
            problems.append(f'{ref.panel}: {ref.topic} has no type in the topic table data')
            continue
        try:
            field_type(store, types[ref.topic], ref.fields)
        except KeyError as exc:
            problems.append(f'{ref.panel}: {ref.topic}: {exc.args[0]}')
    for _output, (name, inputs, _fields, used) in scripts.items():
        for path in used:
            fields = path.split('.')
            if not any(_has(store, types.get(t), fields) for t in inputs):
                problems.append(f'script:{name}: event.message.{path} is a field of none '
                                f'of its inputs {inputs}')
    return problems


def _has(store: Any, msgtype: str | None, fields: list[str]) -> bool:
    if msgtype is None:
        return False
    try:
        field_type(store, msgtype, fields)
    except KeyError:
        return False
    return True


# -- a rendering of the layout's plots from a bag -------------------------------------------


def _series(bag: Any, topic: str, fields: tuple[str, ...], indexes: tuple[int | None, ...]
            ) -> tuple[list[float], list[float]]:
    from biped_balance.report.bagio import typestore

    store = typestore()
    ts, vs = [], []
    for _t, msgtype, log_ns, raw in bag.messages({topic}):
        msg = store.deserialize_cdr(raw, msgtype)
        value: Any = msg
        for f, i in zip(fields, indexes, strict=True):
            value = getattr(value, f)
            if i is not None:
                value = value[i]
        ts.append(log_ns * 1e-9)
        vs.append(float(value))
    return ts, vs


def _script_series(bag: Any, name: str, field: str) -> tuple[list[float], list[float]]:
    """The layout's user scripts, as Python: the same outputs from the bag."""
    if name == 'cop_edges':
        info = json.loads(bag.custom_data.get('biped_balance.run_info', '{}') or '{}')
        model = info.get('model', {})
        half_x = model.get('sagittal', {}).get('foot_half_length_m', 0.07)
        half_y = model.get('frontal', {}).get('foot_half_length_m', 0.115)
        if field in ('cop_x_m', 'cop_y_m'):
            return _series(bag, '/cop', ('point', field[4]), (None, None))
        t, _ = _series(bag, '/cop', ('point', 'x'), (None, None))
        value = {'toe_m': half_x, 'heel_m': -half_x, 'left_m': half_y, 'right_m': -half_y}
        return t, [value[field]] * len(t)
    msg = f'no rendering of script {name}'
    raise ValueError(msg)


def render_layout(bag_path: str | Path, out: str | Path,
                  layout: dict[str, Any] | None = None) -> Path:
    """Draw the layout's panels from a bag (matplotlib): plots, the state, the diagnostics.

    A rendering for the docs of what the layout shows, panel by panel in its arrangement
    (the plots' paths read from the layout), not a Foxglove screenshot.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from biped_balance.report.bagio import open_bag, typestore

    layout = load_layout() if layout is None else layout
    bag = open_bag(bag_path)
    cfg = layout['configById']
    scripts = {script_parts(n['sourceCode'])[1]: n['name']
               for n in layout.get('userNodes', {}).values()}
    fig = plt.figure(figsize=(15, 8))
    grid = fig.add_gridspec(4, 3, width_ratios=(1, 1, 0.9))
    where = {'Plot!ankles': grid[0:2, 0], 'Plot!torques': grid[0:2, 1],
             'Plot!copx': grid[2:4, 0], 'Plot!copy': grid[2:4, 1]}
    t0 = None
    for panel, spec in where.items():
        ax = fig.add_subplot(spec)
        for p in cfg[panel]['paths']:
            ref = parse_path(panel, p['value'])
            if ref.topic in scripts:
                t, v = _script_series(bag, scripts[ref.topic], ref.fields[0])
            else:
                t, v = _series(bag, ref.topic, ref.fields, ref.indexes)
            if not t:
                continue
            t0 = t[0] if t0 is None else t0
            style = '--' if 'edge' in p['label'] else ('-.' if 'applied' in p['label'] else '-')
            ax.plot([x - t0 for x in t], v, style, lw=1.0, label=p['label'])
        ax.set_title(cfg[panel]['foxglovePanelTitle'], fontsize=9)
        ax.legend(fontsize=7, loc='best')
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=7)
    # the state panel: the transitions as a band
    ax = fig.add_subplot(grid[0, 2])
    store = typestore()
    states = [(log * 1e-9, json.loads(store.deserialize_cdr(raw, m).data)['state'])
              for _t, m, log, raw in bag.messages({'/balance/state'})]
    end = max((x for x in _series(bag, '/cop', ('point', 'x'), (None, None))[0]), default=0.0)
    colours = {'init': '#bbbbbb', 'hold': '#f0c040', 'balance': '#50a050', 'fault': '#d04040',
               'estop': '#d04040'}
    for i, (t, st) in enumerate(states):
        t1 = states[i + 1][0] if i + 1 < len(states) else end
        base = t0 or 0.0
        ax.barh(0, max(t1 - t, 1e-3), left=t - base, color=colours.get(st, '#8080ff'))
        if t1 - t > 0.05 * max(end - base, 1e-9):  # a label where it fits
            ax.text(t - base + 0.05, 0, st, va='center', fontsize=8)
    ax.set_yticks([])
    ax.set_title(cfg['StateTransitions!state']['foxglovePanelTitle'], fontsize=9)
    ax.tick_params(labelsize=7)
    # the diagnostics panel: the last /diagnostics statuses
    ax = fig.add_subplot(grid[1:3, 2])
    ax.axis('off')
    last = None
    for _t, m, _log, raw in bag.messages({'/diagnostics'}):
        last = store.deserialize_cdr(raw, m)
    lines = ['(no /diagnostics in the bag)'] if last is None else [
        f'{["OK", "WARN", "ERROR", "STALE"][min(int(s.level), 3)]:<5} {s.name}: '
        f'{s.message[:40]}' for s in last.status]
    ax.text(0.0, 1.0, '\n'.join(lines), va='top', family='monospace', fontsize=7)
    ax.set_title(cfg['DiagnosticSummary!diag']['foxglovePanelTitle'], fontsize=9)
    ax = fig.add_subplot(grid[3, 2])
    ax.axis('off')
    info = json.loads(bag.custom_data.get('biped_balance.run_info', '{}') or '{}')
    laws = info.get('laws', {})
    text = '\n'.join(f'{p}: {v.get("law")} Kd {v.get("kd"):g} Kp {v.get("kp"):g} '
                     f'Kf {v.get("kf"):g}' for p, v in laws.items() if isinstance(v, dict))
    ax.text(0.0, 1.0, text or '(no run_info)', va='top', family='monospace', fontsize=7)
    ax.set_title(cfg['RawMessages!runinfo']['foxglovePanelTitle'], fontsize=9)
    fig.suptitle('config/foxglove_layout.json rendered with matplotlib from a bag '
                 f'({Path(bag_path).name}); time in s from the first message', fontsize=10)
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    if not math.isfinite(end):
        msg = 'no CoP in the bag'
        raise ValueError(msg)
    return out


def main(argv: list[str] | None = None) -> int:
    """Command line: render BAG OUT.png."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print('usage: python -m biped_balance.lab.foxglove BAG OUT.png', file=sys.stderr)
        return 2
    print(render_layout(args[0], args[1]))
    return 0


if __name__ == '__main__':
    sys.exit(main())
