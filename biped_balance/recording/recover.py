"""Read an MCAP file record by record up to a cut (a crash), and rebuild an indexed bag from it.

Usage: python -m biped_balance.recording.recover BAG [OUT]   (OUT default: BAG-recovered)
"""

from __future__ import annotations

import sys
from pathlib import Path

import yaml

from biped_balance.recording.mcap import iter_mcap_messages


def _custom_data(bag: Path) -> dict[str, str]:
    meta = bag / 'metadata.yaml'
    if not meta.exists():
        return {}
    data = yaml.safe_load(meta.read_text(encoding='utf8')) or {}
    custom = data.get('rosbag2_bagfile_information', {}).get('custom_data') or {}
    return {str(k): str(v) for k, v in custom.items()}


def recover_bag(bag: str | Path, out: str | Path | None = None) -> tuple[Path, int]:
    """Rebuild an indexed, closed bag from a bag whose writer died (or any MCAP bag).

    Args:
        bag: the bag directory (with one .mcap and, usually, metadata.yaml).
        out: the new bag directory (must not exist); default `<bag>-recovered`.

    Returns:
        (the new bag directory, messages recovered).

    Raises:
        FileNotFoundError: no .mcap in `bag`.
        FileExistsError: `out` exists.
    """
    from biped_balance.recording.writer import STATE_KEY, BagWriter

    bag = Path(bag)
    files = sorted(bag.glob('*.mcap'))
    if not files:
        msg = f'no .mcap file in {bag}'
        raise FileNotFoundError(msg)
    out = Path(out) if out is not None else bag.with_name(bag.name + '-recovered')
    custom = _custom_data(bag)
    custom.pop(STATE_KEY, None)
    custom['biped_balance.recovered_from'] = str(bag)
    n = 0
    writer = BagWriter(out, custom_data=custom)
    writer.final_state = 'recovered'
    with writer:
        for path in files:
            for m in iter_mcap_messages(path):
                writer.add_topic(m.topic, m.msgtype)
                writer.write(m.topic, m.data, m.log_time_ns)
                n += 1
    return out, n


def main(argv: list[str] | None = None) -> int:
    """Command line: recover BAG [OUT]."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) not in (1, 2):
        print('usage: python -m biped_balance.recording.recover BAG [OUT]', file=sys.stderr)
        return 2
    try:
        out, n = recover_bag(args[0], args[1] if len(args) == 2 else None)
    except (OSError, ValueError) as exc:
        print(f'recover: error: {exc}', file=sys.stderr)
        return 2
    print(f'recovered {n} messages into {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
