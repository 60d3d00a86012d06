#!/usr/bin/env python
"""Benchmarks of pinwalk's hot paths; prints JSON (same as ``pinwalk bench --json``)."""

import sys

from pinwalk.arguments import Parser, script_entry
from pinwalk.output.files import print_json
from pinwalk.studies.bench import run_bench


def main(argv: list[str] | None = None) -> int:
    ap = Parser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = ap.parse_args(argv)
    print_json(run_bench(quick=args.quick))
    return 0


if __name__ == "__main__":
    sys.exit(script_entry(main))
