#!/usr/bin/env python
"""Benchmark of hilrt.motion (DMP fit quality, decode + rollout + waypoint speed) against movement_primitives
and pydmps in the same run. The code is :mod:`hilrt.motion.bench`; see its docstring for what is measured.

    python tools/bench_motion.py [--repeat N] [--json FILE]
"""

import argparse
import sys

from hilrt.motion import bench

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    bench.add_arguments(ap)
    sys.exit(bench.main(ap.parse_args()))
