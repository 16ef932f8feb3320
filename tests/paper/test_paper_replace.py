"""``flexcosim paper --robustness --replace`` and ``flexcosim stability --replace``
(docs/cosimulation.md#bring-your-own-controller): the paper's maps with the PD controller FMU
of tests/helpers/byo_fmus.py in every archive's place, and stability's refusal to predict a
loop whose plant or controller is not the archive's."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from flexcosim.paper.robustness import robustness_section
from flexcosim.studies.robustness import parse_axis, parse_scale
from flexcosim.studies.stability_measure import perturbation_growth

REPO_ROOT = Path(__file__).resolve().parents[2]


def flexcosim(*arguments: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flexcosim", *arguments], cwd=REPO_ROOT,
                          capture_output=True, text=True, timeout=300)


def test_the_paper_maps_run_the_replacing_controller_in_every_archive(
        built: Path, pd_controller, tmp_path: Path) -> None:
    """The archives of Example 1 differ only in their controller's parameters, all of them
    dropped for the PD FMU: every archive's runs measure the same, to the bit."""
    axes = [parse_axis("plant.m_tip=0:0.2:2"), parse_scale("actuator=plant.tau_min,plant.tau_max:0.5:1:2"),
            parse_scale("disturbance=plant.d_cos,plant.d_sin:1:10:2"),
            parse_axis("controller.x1_hat0_error=-1:1:2")]  # left out: the PD has no observer
    robustness_section(1, built, tmp_path, workers=2, stop_time=0.2, resolution=0.5,
                       algorithms=("gauss-seidel",), combined=0, axes=axes,
                       replace={"controller": pd_controller["good"]})
    records = [json.loads(line) for line in
               (tmp_path / "gauss-seidel" / "runs.jsonl").read_text().splitlines()]
    assert len(records) >= 6 * 6
    assert not any("x1_hat0_error" in json.dumps(r["spec"]) for r in records)
    assert all(r["spec"]["replace"][0][0] == "controller" for r in records)
    by_archive: dict[str, list] = {}
    for record in records:
        measured = {k: record.get(k) for k in ("rms_e", "max_abs_u", "max_abs_tau_applied")}
        by_archive.setdefault(record["spec"]["ssp_digest"], []).append(
            (json.dumps(record["spec"]["parameters"]), json.dumps(measured)))
    assert len(by_archive) == 6
    assert len({json.dumps(sorted(runs)) for runs in by_archive.values()}) == 1


def test_paper_refuses_replace_without_robustness(built: Path, pd_controller,
                                                  tmp_path: Path) -> None:
    completed = flexcosim("paper", "--example", "1", "--build", str(built), "--out",
                          str(tmp_path), "--replace", f"controller={pd_controller['good']}")
    assert completed.returncode == 1
    assert completed.stderr.splitlines() == [
        f"flexcosim paper: error: --replace controller={pd_controller['good']}: only with "
        "--robustness (the paper's figures and metrics are of its own laws)"]


def test_stability_refuses_to_predict_a_replaced_controller(built: Path, pd_controller,
                                                            tmp_path: Path) -> None:
    completed = flexcosim("stability", str(built / "ssp" / "example1-ladrc.ssp"), "--steps",
                          "1e-3", "--out", str(tmp_path), "--replace",
                          f"controller={pd_controller['good']}")
    assert completed.returncode == 1
    assert completed.stderr.splitlines()[-1] == (
        f"flexcosim stability: error: --replace controller={pd_controller['good']}: the "
        "prediction linearises the archive's own controller (its model and parameters); "
        "measure a replaced one with `flexcosim study`")


@pytest.mark.parametrize("algorithm", ["jacobi"])
def test_stability_s_measured_runs_carry_a_replaced_reference(built: Path, algorithm: str) -> None:
    """The reference replaced by the ReferenceGenerator FMU as built (the archive's own
    parameters kept, all of its names): the measured growth is the archive's, to the bit."""
    archive = built / "ssp" / "example1-ladrc.ssp"
    own = perturbation_growth(archive, algorithm, 2e-3, 0.5)
    replaced = perturbation_growth(archive, algorithm, 2e-3, 0.5, replace={
        "reference": built / "fmus" / "ReferenceGenerator.fmu"})
    assert own["stable"] and json.dumps(replaced) == json.dumps(own)
