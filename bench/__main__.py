"""python -m bench NAME [options]: run one benchmark and print its figures."""

from __future__ import annotations

import argparse
import importlib

BENCHMARKS = {
    "adaptation": "bench.adaptation",
    "controller": "bench.controller",
    "fmu": "bench.fmu",
    "hil": "bench.hil",
    "master": "bench.master",
    "link": "bench.link",
    "split": "bench.split",
    "sweep": "bench.sweep",
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench", description=__doc__)
    parser.add_argument("name", choices=sorted(BENCHMARKS), help="which benchmark")
    parser.add_argument("--rounds", type=int, default=7, help="alternating rounds (default 7)")
    parser.add_argument("--steps", type=int, default=5000, help="steps per round (default 5000)")
    args = parser.parse_args(argv)
    module = importlib.import_module(BENCHMARKS[args.name])
    return int(module.run(rounds=args.rounds, steps=args.steps) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
