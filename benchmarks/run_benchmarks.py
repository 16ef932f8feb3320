"""`make bench`: run every benchmark, print the tables, write benchmarks/results/*.json.

Usage: python benchmarks/run_benchmarks.py [--build build] [--only plant ...]
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
# the repository these benchmarks live in comes first: an installed (or editable) flexcosim
# elsewhere must not be the code that is measured
sys.path[:0] = [str(HERE.parent), str(HERE)]

import bench_batches  # noqa: E402
import bench_controller  # noqa: E402
import bench_floor  # noqa: E402
import bench_master  # noqa: E402
import bench_native  # noqa: E402
import bench_plant  # noqa: E402
import bench_results  # noqa: E402
import bench_robustness  # noqa: E402
import bench_study  # noqa: E402

BENCHMARKS = {"plant": bench_plant, "controller": bench_controller, "master": bench_master,
              "floor": bench_floor, "study": bench_study, "native": bench_native,
              "robustness": bench_robustness, "results": bench_results,
              "batches": bench_batches}


def machine() -> str:
    import os

    return (f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
            f"{platform.platform()}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="flexcosim benchmarks")
    parser.add_argument("--build", default="build")
    parser.add_argument("--only", nargs="*", choices=sorted(BENCHMARKS))
    args = parser.parse_args(argv)
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    print(f"machine: {machine()}\n")
    for name in args.only or BENCHMARKS:
        module = BENCHMARKS[name]
        result = module.run(Path(args.build))
        result["machine"] = machine()
        (out / f"{name}.json").write_text(json.dumps(result, indent=2))
        print(f"## {name}\n\n{module.report(result)}\n", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
