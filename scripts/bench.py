#!/usr/bin/env python
"""Benchmarks of pinwalk's hot paths; prints JSON (same as ``pinwalk bench --json``)."""

import argparse
import sys

from pinwalk import print_json, run_bench

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = ap.parse_args()
    print_json(run_bench(quick=args.quick))
    sys.exit(0)
