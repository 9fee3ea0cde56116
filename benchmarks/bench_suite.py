"""The benchmark suite of ``symtdc bench``, as a script.

    python benchmarks/bench_suite.py [--out out/bench] [--repeats 5] [--quick]

Prints every timing (medians, ratios, all in one run) and writes bench.json, bench.md and
scaling.png; docs/performance.md explains them.
"""

from __future__ import annotations

import sys

from symtdc.cli.main import main

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
