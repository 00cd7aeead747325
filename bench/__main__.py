"""Run every benchmark and write one JSON: ``python -m bench --json FILE [--only NAME ...]``.

Each ``bench/bench_<name>.py`` exposes ``run() -> dict``; the runner imports them in name
order, prints each result as it arrives and writes ``{name: result}`` with the machine's
description.  Ratios that matter are computed inside each benchmark from figures measured in
the same run (these machines are noisy: compare side by side, never against a stored number).
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import pkgutil
import platform
import sys
import time
from pathlib import Path
from typing import Any

import bench


def available() -> list[str]:
    """Names of the benchmark modules (``bench_<name>.py``)."""
    return sorted(m.name[len("bench_"):] for m in pkgutil.iter_modules(bench.__path__)
                  if m.name.startswith("bench_"))


def main(argv: list[str] | None = None) -> int:
    """Run the benchmarks asked for, print each result and write the JSON.

    Args:
        argv: command-line arguments; None: ``sys.argv[1:]``.

    Returns:
        The process exit code.
    """
    ap = argparse.ArgumentParser(prog="python -m bench", description=__doc__.split("\n")[0])
    ap.add_argument("--json", type=Path, default=None, help="write all results here")
    ap.add_argument("--only", nargs="+", default=None, metavar="NAME",
                    help=f"run only these (available: {', '.join(available())})")
    args = ap.parse_args(argv)
    names = available()
    if args.only:
        unknown = sorted(set(args.only) - set(names))
        if unknown:
            print(f"error: unknown benchmark(s) {', '.join(unknown)}; available: {', '.join(names)}",
                  file=sys.stderr)
            return 2
        names = [n for n in names if n in args.only]
    results: dict[str, Any] = {"machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                                           "platform": platform.platform()}}
    for name in names:
        t0 = time.perf_counter()
        print(f"== {name}", flush=True)
        res = importlib.import_module(f"bench.bench_{name}").run()
        res["wall_s"] = round(time.perf_counter() - t0, 2)
        results[name] = res
        print(json.dumps(res, indent=2), flush=True)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
