"""Run every benchmark module in bench/ and print one figure per line (`--json`: JSON lines).

Each module `bench/bench_*.py` exposes `run(quick: bool) -> list[dict]`, every dict with
keys `name`, `value`, `unit`. Figures are printed, never asserted.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
from pathlib import Path


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    if spec is None or spec.loader is None:
        msg = f'cannot load benchmark module {path}'
        raise ImportError(msg)
    module = importlib.util.module_from_spec(spec)
    # registered by name, so that dataclasses and process pools (pickling by module name)
    # find the module
    sys.modules[path.stem] = module
    spec.loader.exec_module(module)
    return module


def main(argv: list[str] | None = None) -> int:
    """Run the benchmarks and print their figures."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--json', action='store_true', help='one JSON object per line')
    parser.add_argument('--quick', action='store_true', help='short runs (smoke test)')
    parser.add_argument('--only', default='', help='run only modules whose name contains this')
    args = parser.parse_args(argv)
    here = Path(__file__).resolve().parent
    for path in sorted(here.glob('bench_*.py')):
        if args.only and args.only not in path.stem:
            continue
        for row in _load(path).run(quick=args.quick):
            if args.json:
                print(json.dumps(row), flush=True)
            else:
                print(f"{row['name']:<40} {row['value']:>14.6g} {row['unit']}", flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
