"""Wall time per macro step: the native (C) FMUs against the pythonfmu FMUs, in our master and
in libcosim, on the same archive.

Example 1 with the chattering-free law (``example1-cf-atsmc.ssp`` and its native twin
``ssp/native/example1-cf-atsmc.ssp``; law 1 diverges under libcosim's Jacobi scheme at 1 ms),
1 ms over 20 s, interleaved round by round, medians (the variants of bench_master.py):

- ``master_{gs,jacobi}_{pythonfmu,native}``: orchestrator.master.Master, recording every
  output at every step;
- ``libcosim_{pythonfmu,native}``: libcosim's fixed-step algorithm, recording the outputs;
- ``pure``: the pure Python modules in a plain loop (no FMI): the floor of the Python models.

Usage: python benchmarks/bench_native.py [--build build] [--rounds 5]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_master import ARCHIVE, STEP, STOP, _libcosim, _master, _pure  # noqa: E402
from timing import interleaved  # noqa: E402

STEPS = round(STOP / STEP)


def run(build: Path, rounds: int = 5) -> dict:
    """Median wall time per macro step [us] of each variant, and the speed-ups."""
    archives = {"pythonfmu": build / "ssp" / ARCHIVE, "native": build / "ssp" / "native" / ARCHIVE}
    if not archives["native"].exists():
        raise SystemExit(f"{archives['native']} not found: build with a C compiler first")
    variants = {}
    for kind, archive in archives.items():
        variants[f"master_gs_{kind}"] = _master(archive, "gauss-seidel")
        variants[f"master_jacobi_{kind}"] = _master(archive, "jacobi")
        variants[f"libcosim_{kind}"] = _libcosim(archive)
    variants["pure"] = _pure()
    median, samples = interleaved(variants, rounds, STEPS)
    ratios = {
        "master_gs_speedup": median["master_gs_pythonfmu"] / median["master_gs_native"],
        "master_jacobi_speedup": median["master_jacobi_pythonfmu"] / median["master_jacobi_native"],
        "libcosim_speedup": median["libcosim_pythonfmu"] / median["libcosim_native"],
        "master_jacobi_native_over_libcosim_native":
            median["master_jacobi_native"] / median["libcosim_native"],
    }
    return {"archive": ARCHIVE, "us_per_step": median, "samples": samples, "ratios": ratios}


def report(result: dict) -> str:
    us, ratios = result["us_per_step"], result["ratios"]
    rows = [
        f"| {result['archive']}, 20 s at 1 ms | pythonfmu FMUs, us | native FMUs, us | speed-up |",
        "|---|---|---|---|",
    ]
    for label, key, ratio in (("our master, Gauss-Seidel", "master_gs", "master_gs_speedup"),
                              ("our master, Jacobi", "master_jacobi", "master_jacobi_speedup"),
                              ("libcosim (fixed step)", "libcosim", "libcosim_speedup")):
        rows.append(f"| {label} | {us[key + '_pythonfmu']:.1f} | {us[key + '_native']:.1f} | "
                    f"{ratios[ratio]:.1f} |")
    rows += ["", f"pure Python modules in a loop (no FMI): {us['pure']:.1f} us per step",
             "our master (Jacobi) / libcosim on the native archive: "
             f"{ratios['master_jacobi_native_over_libcosim_native']:.2f}"]
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build", default="build")
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args(argv)
    result = run(Path(args.build), args.rounds)
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    (out / "native.json").write_text(json.dumps(result, indent=2))
    print(report(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
