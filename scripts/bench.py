#!/usr/bin/env python
"""Benchmarks of pinwalk's hot paths; prints JSON (same as ``pinwalk bench --json``)."""

import sys

from pinwalk import (
    Parser,
    print_json,
    run_bench,
    script_entry,
)


def main(argv: list[str] | None = None) -> int:
    ap = Parser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = ap.parse_args(argv)
    print_json(run_bench(quick=args.quick))
    return 0


if __name__ == "__main__":
    sys.exit(script_entry(main))
