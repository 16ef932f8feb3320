"""``make demo``: what a new user sees first, run from the freshly built FMUs and archives.

1. The paper's two examples (``flexcosim paper --example 1`` and ``2``): figures, metrics
   tables and CSV files under results/example1 and results/example2.
2. The plant FMU alone, open loop through FMPy's own ``simulate_fmu``: a torque pulse on the
   hub of Example 1's plant (results/plant-open-loop.csv and .png).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from flexcosim.cli.main import main as cli_main


def plant_open_loop(build: Path, out: Path) -> list[Path]:
    """Simulate FlexibleLinkPlant.fmu for 5 s under a 0.5 s torque pulse; return the files."""
    from fmpy import simulate_fmu
    from fmpy.util import write_csv

    fmu = build / "fmus" / "FlexibleLinkPlant.fmu"
    torque = np.array([(0.0, 1.0, 0.0), (0.5, 1.0, 0.0), (0.5, 0.0, 0.0), (5.0, 0.0, 0.0)],
                      dtype=[("time", float), ("tau", float), ("tau_ext", float)])
    result = simulate_fmu(str(fmu), stop_time=5.0, output_interval=1e-3, input=torque,
                          start_values={"theta0": 0.0, "dtheta0": 0.0, "d_cos": 0.0, "d_sin": 0.0})
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / "plant-open-loop.csv"
    write_csv(str(csv_path), result)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    axes[0].plot(result["time"], result["theta"], label="hub angle theta")
    axes[0].plot(result["time"], result["tip_angle"], "--", label="tip angle")
    axes[0].set_ylabel("angle [rad]")
    axes[0].legend()
    axes[1].plot(result["time"], 1e3 * result["tip_deflection"])
    axes[1].set_ylabel("tip deflection [mm]")
    axes[2].plot(result["time"], result["energy"])
    axes[2].set_ylabel("energy [J]")
    axes[2].set_xlabel("time [s]")
    fig.suptitle("FlexibleLinkPlant.fmu, 1 N.m torque pulse for 0.5 s (no disturbance)")
    fig.tight_layout()
    png_path = out / "plant-open-loop.png"
    fig.savefig(png_path, dpi=120)
    plt.close(fig)
    return [csv_path, png_path]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="flexcosim demo")
    parser.add_argument("--build", default="build")
    parser.add_argument("--out", default="results")
    args = parser.parse_args(argv)

    for example in (1, 2):
        status = cli_main(["paper", "--example", str(example), "--build", args.build,
                           "--out", str(Path(args.out) / f"example{example}")])
        if status:
            return status
    for path in plant_open_loop(Path(args.build), Path(args.out)):
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
