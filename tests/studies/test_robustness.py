"""Robustness maps: the pure bisection and verdict functions, and a map of a real loop FMU whose
boundary is known in closed form (tests/helpers/loop_fmu.py)."""

from __future__ import annotations

import math
import zipfile
from pathlib import Path

import numpy as np
import pytest
from paths import HELPERS

from flexcosim.runs.setup import SetupError
from flexcosim.studies.robustness import (
    Axis,
    Bracket,
    RobustnessConfig,
    VerdictOptions,
    at_position,
    band_text,
    bands,
    brackets_around,
    combined_points,
    halton,
    integer_axis,
    narrow,
    parse_axis,
    parse_scale,
    resolved,
    run_robustness,
    settling_time,
    step_axis,
    suffix_max,
    trend,
    verdict,
    verdict_changes,
    write_results,
)

HERE = HELPERS

#: The loop FMU is the whole closed loop: it plays every role (its e is the error).
LOOP_ROLES = {"plant": "controller", "reference": "controller"}


# -- parsing ----------------------------------------------------------------------------------
def test_a_range_of_integers_is_a_real_range() -> None:
    axis = parse_axis("plant.m_tip=0:1:5")
    assert axis.grid() == [0.0, 0.25, 0.5, 0.75, 1.0]


def test_an_integer_axis_runs_integers_and_stops_between_adjacent_ones() -> None:
    """A small range is every integer; a wide one N points rounded to distinct integers (in
    log when wide and positive); bisection points are integers strictly inside a bracket, and
    a bracket between adjacent integers is resolved whatever the resolution."""
    small = integer_axis(parse_axis("sensor.delay_samples=0:4"), "sensor.delay_samples", "x")
    assert small.grid() == [0.0, 1.0, 2.0, 3.0, 4.0]
    wide = integer_axis(parse_axis("sensor.delay_samples=0:10"), "sensor.delay_samples", "x")
    assert wide.grid() == [0.0, 2.0, 3.0, 5.0, 7.0, 8.0, 10.0]
    counts = integer_axis(parse_axis("s.counts=256:65536:5"), "s.counts", "x")
    assert counts.grid() == [256.0, 1024.0, 4096.0, 16384.0, 65536.0]
    assert counts.midpoint(256.0, 4096.0) == 1024.0
    # the nominal 0 (an exact encoder) lies beyond LOW of the log axis: measured linearly
    assert Bracket(0.0, 256.0).width(counts) == pytest.approx(256.0 / 65280.0)
    assert resolved(Bracket(0.0, 256.0), counts, 0.02)
    assert wide.midpoint(3.0, 5.0) == 4.0 and wide.midpoint(2.0, 3.0) == 2.0
    assert not resolved(Bracket(3.0, 5.0), wide, 0.1)
    assert resolved(Bracket(4.0, 5.0), wide, 1e-6)
    assert at_position(wide, 0.34) == 3.0  # the combined mode's sample points are integers
    (band,) = bands(wide, [0.0, 3.0, 4.0, 5.0], [True, True, True, False])
    assert (band["lower"], band["upper"], band["upper_diverged"]) == (0.0, 4.0, 5.0)


@pytest.mark.parametrize(("text", "says"), [
    ("s.d=0:4.5", "s.d is Integer in the FMU, so LOW and HIGH must be integers (got 0:4.5)"),
    ("s.d=0.5:4", "s.d is Integer in the FMU, so LOW and HIGH must be integers (got 0.5:4)"),
])
def test_a_non_integer_end_of_an_integer_axis_is_refused(text: str, says: str) -> None:
    with pytest.raises(SetupError, match=r"^--axis .*") as caught:
        integer_axis(parse_axis(text), "s.d", f"--axis {text}")
    assert says in str(caught.value) and "\n" not in str(caught.value)


def test_wide_positive_ranges_are_log_spaced() -> None:
    axis = parse_scale("disturbance=plant.d_cos,plant.d_sin:1:100:3")
    assert axis.references == ("plant.d_cos", "plant.d_sin")
    assert axis.grid() == pytest.approx([1.0, 10.0, 100.0])
    assert axis.midpoint(1.0, 100.0) == pytest.approx(10.0)


@pytest.mark.parametrize("text", ["plant.m_tip", "m_tip=0:1", "plant.m_tip=1:0", "plant.m_tip=a:1",
                                  "plant.m_tip=0:1:2:3"])
def test_bad_axes_are_refused_in_one_line(text: str) -> None:
    with pytest.raises(SetupError, match="--axis"):
        parse_axis(text)


def test_steps_are_an_axis() -> None:
    axis = step_axis([0.05, 0.001, 0.01])
    assert (axis.kind, axis.grid()) == ("step", [0.001, 0.01, 0.05])
    with pytest.raises(SetupError, match="--steps"):
        step_axis([0.001, -0.01])


# -- bisection --------------------------------------------------------------------------------
def test_brackets_around_the_nominal_point() -> None:
    values = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    bounded = [False, True, True, False, True, False]
    found = brackets_around(values, bounded, nominal=2.0)
    assert found["lower"] == Bracket(1.0, 0.0)
    assert found["upper"] == Bracket(2.0, 3.0)
    assert (found["low_end"], found["high_end"], found["islands"]) == (1.0, 2.0, 1)
    open_ended = brackets_around(values[:3], [True] * 3, nominal=0.0)
    assert open_ended["lower"] is None and open_ended["upper"] is None
    assert brackets_around(values, [False] * 6, nominal=2.0)["nominal_bounded"] is False


def test_every_change_of_verdict_is_bracketed_and_every_band_reported() -> None:
    """Not only the first change from the nominal point: a bounded band beyond a diverged
    value is bisected on both sides and reported with its ends (the middles of the brackets)."""
    axis = Axis("x", "parameter", ("c.x",), 0.0, 5.0)
    values = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    bounded = [False, True, True, False, True, False]
    assert verdict_changes(values, bounded) == [Bracket(1.0, 0.0), Bracket(2.0, 3.0),
                                                Bracket(4.0, 3.0), Bracket(4.0, 5.0)]
    found = bands(axis, values, bounded)
    assert [(b["lower"], b["upper"]) for b in found] == [(0.5, 2.5), (3.5, 4.5)]
    assert [band_text(b) for b in bands(axis, values[1:3], [True, True])] == ["[1 (end), 2 (end)]"]


def test_the_combined_mode_takes_the_corners_and_a_halton_sample() -> None:
    """Halton's first points in bases 2 and 3 (1/2, 1/3), (1/4, 2/3), (3/4, 1/9); on a
    log-spaced axis the sample is spread in log."""
    assert np.allclose(halton(3, 2), [[0.5, 1 / 3], [0.25, 2 / 3], [0.75, 1 / 9]])
    payload = parse_axis("plant.m_tip=0:0.2")
    disturbance = parse_scale("disturbance=plant.d_cos,plant.d_sin:1:100")
    points = combined_points([payload, disturbance], 2)
    assert [label for label, _ in points] == ["corner 1", "corner 2", "corner 3", "corner 4",
                                              "sample 1", "sample 2"]
    assert points[3][1] == (0.2, 100.0)
    assert points[4][1] == pytest.approx((0.1, 100.0 ** (1 / 3)))


def test_bisection_converges_to_a_known_boundary() -> None:
    axis = Axis("x", "parameter", ("c.x",), 0.0, 10.0)
    bracket = Bracket(bounded=0.0, diverged=10.0)
    boundary = math.pi
    while not resolved(bracket, axis, 1e-4):
        value = axis.midpoint(bracket.bounded, bracket.diverged)
        bracket = narrow(bracket, value, value < boundary)
    assert bracket.bounded <= boundary <= bracket.diverged
    assert bracket.diverged - bracket.bounded <= 1e-3


# -- verdicts ---------------------------------------------------------------------------------
def _signals(time: np.ndarray, error: np.ndarray, gain: np.ndarray) -> dict[str, np.ndarray]:
    return {"time": time, "suffix_max_e": suffix_max(error), "theta_hat": gain}


def test_suffix_max_and_settling() -> None:
    error = np.array([3.0, -2.0, 0.5, np.nan, 0.01, -0.001])
    assert list(suffix_max(error)) == [np.inf, np.inf, np.inf, np.inf, 0.01, 0.001]
    time = np.arange(6.0)
    assert settling_time(time, suffix_max(error), 0.02) == 4.0
    assert math.isnan(settling_time(time, suffix_max(error), 1e-4))


def test_a_late_recovery_is_bounded_and_reported() -> None:
    time = np.linspace(0.0, 20.0, 2001)
    error = np.where(time < 17.0, 0.5 * np.sin(10 * time), 1e-4)
    judged = verdict({"completed": True, "max_abs_e_window": 0.5},
                     _signals(time, error, np.full_like(time, 5.0)), VerdictOptions(), window=5.0)
    assert judged["verdict"] == "bounded" and judged["late_recovery"]
    assert judged["settling_time"] == pytest.approx(17.0, abs=0.02)
    assert not judged["gain_drift"] and judged["theta_hat_trend"] == pytest.approx(0.0, abs=1e-12)


def test_a_drifting_gain_and_divergence() -> None:
    time = np.linspace(0.0, 20.0, 2001)
    gain = 5.0 + 0.5 * time           # +2.5 over the last 5 s: 20 % of 12.5
    judged = verdict({"completed": True, "max_abs_e_window": 1e-3},
                     _signals(time, np.full_like(time, 1e-3), gain), VerdictOptions(), window=5.0)
    assert judged["gain_drift"] and judged["theta_hat_trend"] == pytest.approx(0.5)
    assert trend(time, gain, 15.0) == pytest.approx(0.5)
    worse = verdict({"completed": True, "max_abs_e_window": 1.5}, None, VerdictOptions(), 5.0)
    failed = verdict({"completed": False, "max_abs_e_window": 0.0}, None, VerdictOptions(), 5.0)
    assert worse["verdict"] == failed["verdict"] == "diverged"


# -- a real loop FMU with a known boundary ------------------------------------------------------
@pytest.fixture(scope="module")
def loop_ssp(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """tests/helpers/loop_fmu.py built with pythonfmu (patched as the build patches ours) in an .ssp."""
    from pythonfmu.builder import FmuBuilder

    from flexcosim.packaging.pythonfmu_patch import patch_fmu_entries
    from flexcosim.system.model import System
    from flexcosim.system.ssp import write_ssp

    folder = tmp_path_factory.mktemp("loop")
    built = Path(FmuBuilder.build_FMU(HERE / "loop_fmu.py", dest=folder / "raw"))
    fmu = folder / built.name
    with zipfile.ZipFile(built) as source:
        entries = [(info, source.read(info.filename)) for info in source.infolist()]
    with zipfile.ZipFile(fmu, "w") as target:
        for info, payload in patch_fmu_entries(entries, built.stem):
            target.writestr(info, payload)
    system = System(name="loop", stop_time=1.0, step_size=1e-3)
    system.add_component("controller", fmu, {"k": 1000.0, "x0": 1.0})
    return write_ssp(system, folder / "loop.ssp")


@pytest.mark.slow
def test_bisection_finds_the_loop_boundary(loop_ssp: Path, tmp_path: Path) -> None:
    """|e| at the start of the final window [0.75, 1] s is |1 - k h|^750: it exceeds the bound
    0.5 exactly above k_b = (1 + 0.5^(1/750)) / h, the boundary the map must bracket to its
    resolution (0.001 of the 2000-wide axis: 2)."""
    h, bound, n = 1e-3, 0.5, 750
    expected = (1.0 + bound ** (1.0 / n)) / h
    config = RobustnessConfig([loop_ssp], [parse_axis("controller.k=1000:3000:5")],
                              resolution=0.001, options=VerdictOptions(bound=bound, window=0.25),
                              **LOOP_ROLES)
    result = run_robustness(config, out=tmp_path, workers=1)
    row = result.boundary("loop", "controller.k")
    assert row["upper_bounded"] <= expected <= row["upper_diverged"]
    assert row["upper_diverged"] - row["upper_bounded"] <= 2.0 + 1e-9
    assert row["lower_diverged"] is None and row["lower"] == 1000.0
    paths = write_results(result, tmp_path)
    header = paths[0].read_text().splitlines()[0].split(",")
    for column in ("archive", "axis", "value", "verdict", "rms_e", "max_abs_tau_applied",
                   "max_theta_hat", "theta_hat_trend", "settling_time"):
        assert column in header


def test_the_combined_mode_gives_the_closed_form_verdicts(loop_ssp: Path, tmp_path: Path) -> None:
    """k and x0 together: |e| at the start of the final window is x0 |1 - k h|^750, so each
    corner and Halton point is bounded exactly when that is <= 0.5; the share counts them."""
    h, bound, n = 1e-3, 0.5, 750
    config = RobustnessConfig([loop_ssp], [parse_axis("controller.k=1000:3000:2"),
                                           parse_axis("controller.x0=0.2:1:2")],
                              resolution=0.5, options=VerdictOptions(bound=bound, window=0.25),
                              combined=6, **LOOP_ROLES)
    result = run_robustness(config, out=tmp_path, workers=1)
    assert len(result.combined) == 4 + 6
    for row in result.combined:
        expected = row["controller.x0"] * abs(1.0 - row["controller.k"] * h) ** n <= bound
        assert (row["verdict"] == "bounded") == expected, row
    (share,) = result.shares
    assert share["bounded"] == sum(r["verdict"] == "bounded" for r in result.combined)
    assert 0 < share["bounded"] < share["points"] == 10
    assert {p.name for p in write_results(result, tmp_path)} >= {"combined.csv", "combined-shares.csv"}


def test_a_resumed_map_reruns_only_missing_runs(loop_ssp: Path, tmp_path: Path) -> None:
    config = RobustnessConfig([loop_ssp], [parse_axis("controller.k=1000:3000:3")],
                              resolution=0.05, options=VerdictOptions(bound=0.5, window=0.25),
                              **LOOP_ROLES)
    first = run_robustness(config, out=tmp_path, workers=1)
    journal = tmp_path / "runs.jsonl"
    lines = journal.read_text().splitlines(keepends=True)
    journal.write_text("".join(lines[:-2]))
    again = run_robustness(config, out=tmp_path, workers=1)
    assert (again.executed, again.reused) == (2, len(lines) - 2)
    assert [r["verdict"] for r in again.runs] == [r["verdict"] for r in first.runs]
    assert run_robustness(config, out=tmp_path, workers=1).executed == 0


# -- the robust archives -------------------------------------------------------------------------
#: (archive, parameter overrides, step, schemes where the paper variant diverges, whether the
#: robust variant also tracks to TRACKING): points the maps found where the paper variant
#: diverges and its robust variant must stay bounded under both coupling schemes, at least one
#: on every axis where the paper variant diverges (docs/robustness.md#what-the-maps-show; 20 s).
BOTH = ("gauss-seidel", "jacobi")
WIDENED = [
    ("example1-atsmc", {"plant.m_tip": 0.03}, 1e-3, BOTH, True),
    ("example1-atsmc", {"plant.m_tip": 0.1}, 1e-3, BOTH, True),
    ("example1-atsmc", {"plant.tau_min": -2.1, "plant.tau_max": 2.0}, 1e-3, BOTH, True),
    ("example1-atsmc", {"plant.d_cos": 20.0, "plant.d_sin": 60.0}, 1e-3, BOTH, True),
    ("example1-atsmc", {}, 0.02, BOTH, False),
    ("example1-atsmc", {"reference.omega": 4.0}, 1e-3, ("jacobi",), True),
    ("example2-atsmc", {"plant.m_tip": 0.1}, 1e-3, BOTH, True),
    ("example2-atsmc", {"plant.theta0": 4.5}, 1e-3, BOTH, True),
    # beyond the actuator: tracking sin(3.3 t) needs 2.08 N.m, the actuator gives 2
    ("example2-atsmc", {"reference.omega": 3.3}, 1e-3, BOTH, False),
    ("example1-cf-atsmc", {"plant.tau_min": -2.1, "plant.tau_max": 2.0}, 1e-3, BOTH, True),
    ("example1-cf-atsmc", {"plant.d_cos": 29.0, "plant.d_sin": 87.0}, 1e-3, BOTH, True),
    ("example1-cf-atsmc", {"controller.x1_hat0_error": 1.0}, 1e-3, ("jacobi",), True),
    ("example1-cf-atsmc", {}, 0.01, ("jacobi",), False),
    ("example2-cf-atsmc", {"plant.tau_min": -0.5, "plant.tau_max": 0.4}, 1e-3, ("gauss-seidel",),
     False),
    ("example2-cf-atsmc", {"controller.x1_hat0_error": 0.6}, 1e-3, BOTH, True),
    ("example2-cf-atsmc", {}, 0.005, ("jacobi",), False),
]

#: Tracking the robust archives must keep at a 1 ms step: RMS e over 5-20 s [rad].
TRACKING = 5e-3


def _measured(ssp: Path, parameters: dict, step: float, algorithm: str,
              window_start: float = 15.0) -> tuple[str, float]:
    """(verdict over [window_start, 20] s, RMS e there) of one 20 s run."""
    from flexcosim.runs.run import RunSpec
    from flexcosim.runs.store import content_digest
    from flexcosim.studies.robustness import measure_point

    spec = RunSpec(str(ssp), content_digest(ssp), algorithm, step, 20.0, window_start, 1.0,
                   parameters=tuple(sorted(parameters.items())))
    outcome = measure_point(spec)
    judged = verdict(outcome["record"], outcome["signals"], VerdictOptions(), 20.0 - window_start)
    return judged["verdict"], outcome["record"].get("rms_e", math.nan)


def _native(built: Path) -> Path:
    """The native archives (bit-identical to the pythonfmu ones: tests/fmus/test_native_fmus.py)."""
    folder = built / "ssp" / "native"
    if not folder.is_dir():
        pytest.skip("no native FMUs: the build found no C compiler")
    return folder


@pytest.mark.parametrize("algorithm", BOTH)
@pytest.mark.parametrize(("archive", "parameters", "step", "paper_diverges", "tracks"), WIDENED,
                         ids=[f"{a}-{'-'.join(p) or 'step'}-{h:g}" for a, p, h, _, _ in WIDENED])
def test_robust_archives_hold_where_the_paper_laws_diverge(
        built: Path, archive: str, parameters: dict, step: float, paper_diverges: tuple,
        tracks: bool, algorithm: str) -> None:
    """Bounded under both schemes where the paper variant diverges; at 1 ms, where the maps
    say so, also tracking: RMS e over 5-20 s below 5e-3 rad."""
    ssp = _native(built)
    if algorithm in paper_diverges:
        assert _measured(ssp / f"{archive}.ssp", parameters, step, algorithm)[0] == "diverged"
    judged, rms = _measured(ssp / f"{archive}-robust.ssp", parameters, step, algorithm,
                            5.0 if tracks else 15.0)
    assert judged == "bounded"
    if tracks:
        assert rms < TRACKING


#: README's disturbance claim per example: (example, law, nominal d_cos and d_sin, the factor
#: the robust archives track at, the factor where they no longer can)
DISTURBANCE_REACH = [(1, "atsmc", (0.1, 0.3), 200.0, None), (1, "cf-atsmc", (0.1, 0.3), 200.0, None),
                     (2, "atsmc", (1.0, 3.0), 6.0, 10.0), (2, "cf-atsmc", (1.0, 3.0), 6.0, 10.0)]


@pytest.mark.parametrize("algorithm", BOTH)
@pytest.mark.parametrize(("example", "law", "nominal", "tracks", "beyond"), DISTURBANCE_REACH)
def test_robust_archives_reach_the_disturbance_the_readme_states(
        built: Path, example: int, law: str, nominal: tuple, tracks: float,
        beyond: float | None, algorithm: str) -> None:
    """README: tracking (RMS e over 5-20 s below 5e-3 rad) up to 200 x the disturbance in
    Example 1 and 6 x in Example 2, diverged at 10 x there (2.41 and 1.31 rad: its 2 N.m
    actuator holds about 6.5 x, docs/robustness.md)."""
    archive = _native(built) / f"example{example}-{law}-robust.ssp"

    def scaled(factor: float) -> dict:
        return {"plant.d_cos": nominal[0] * factor, "plant.d_sin": nominal[1] * factor}

    judged, rms = _measured(archive, scaled(tracks), 1e-3, algorithm, 5.0)
    assert judged == "bounded" and rms < TRACKING, (judged, rms)
    if beyond is not None:
        assert _measured(archive, scaled(beyond), 1e-3, algorithm)[0] == "diverged"


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("archive", [f"example{n}-{law}" for n in (1, 2) for law in ("atsmc", "cf-atsmc")])
def test_robust_archives_track_at_the_nominal_point_in_both_schemes(
        built: Path, archive: str, algorithm: str) -> None:
    """At 1 ms, nominal: RMS e over 5-20 s below 5e-3 rad and within 2 x the paper law's under
    the same scheme (Jacobi: 70 x better for law 1, whose measured-torque observer diverged
    there before the torque was paired with its command)."""
    ssp = _native(built)
    paper = _measured(ssp / f"{archive}.ssp", {}, 1e-3, algorithm, 5.0)[1]
    judged, rms = _measured(ssp / f"{archive}-robust.ssp", {}, 1e-3, algorithm, 5.0)
    assert judged == "bounded" and rms < TRACKING and rms <= 2.0 * paper


def test_law_1_actuator_axis_has_the_known_bounded_band(built: Path, tmp_path: Path) -> None:
    """Law 1, Example 1, actuator 0.36-0.46 x (11 points, 20 s, Gauss-Seidel): bounded from
    0.383 to 0.396 x, diverged from 0.397 to 0.421 x (0.40 x: max |e| 25 rad over the final
    window), bounded again above: both bands reported, and the one around the nominal point
    contains no diverged point (docs/robustness.md#what-the-maps-show)."""
    config = RobustnessConfig([_native(built) / "example1-atsmc.ssp"],
                              [parse_scale("actuator=plant.tau_min,plant.tau_max:0.36:0.46:11")],
                              resolution=0.05)
    result = run_robustness(config, out=tmp_path, workers=2)
    row = result.boundary("example1-atsmc", "actuator")
    assert row["islands"] == 1
    assert row["bands"] == "[0.383, 0.396]; [0.421, 1 (end)]"
    assert 0.42 < row["lower"] < 0.4225 and row["upper_diverged"] is None
    diverged = [r["value"] for r in result.runs if r["verdict"] == "diverged"]
    assert all(v < row["lower"] for v in diverged) and any(0.4 <= v <= 0.42 for v in diverged)


# -- the paper's robustness section ---------------------------------------------------------------
def _boundary(archive: str, axis: str, upper_diverged: float | None) -> dict:
    return {"archive": archive, "axis": axis, "nominal": 1.0, "tested_low": 0.1,
            "tested_high": 2.0, "nominal_bounded": True, "lower": 0.1, "lower_bounded": 0.1,
            "lower_diverged": None, "upper": 1.5 if upper_diverged else 2.0,
            "upper_bounded": 1.4 if upper_diverged else 2.0, "upper_diverged": upper_diverged,
            "islands": 0, "resolution": 0.05, "log_spaced": False,
            "bands": "[0.1 (end), 1.5]" if upper_diverged else "[0.1 (end), 2 (end)]"}


def test_the_claims_rows_state_the_measured_boundaries(tmp_path: Path) -> None:
    from flexcosim.paper.robustness import boundaries_table, robustness_claims, write_summary
    from flexcosim.studies.robustness import RobustnessResult

    axes = ["plant.m_tip", "actuator", "disturbance"]
    rows = [_boundary(f"example1-{law}", axis, 1.6 if (law, axis) == ("atsmc", "plant.m_tip") else None)
            for law in ("atsmc", "cf-atsmc") for axis in axes]
    result = RobustnessResult({"axes": [{"name": a} for a in axes], "resolution": 0.05}, [], rows)
    boundedness, saturation, parametric = robustness_claims(result, 1, "gauss-seidel")
    assert not boundedness.holds and saturation.holds and not parametric.holds
    assert "law 1: plant.m_tip [0.1 (end), 1.5]" in parametric.evidence
    assert boundaries_table(result)[2] == ("| example1-atsmc | [0.1 (end), 1.5] | [0.1 (end), 2 (end)] "
                                           "| [0.1 (end), 2 (end)] |")
    text = write_summary({"gauss-seidel": result}, [boundedness, saturation, parametric], 1,
                         tmp_path / "r.md").read_text()
    assert boundaries_table(result)[2] in text and "| no |" in text and "| yes |" in text


@pytest.mark.parametrize(("axis", "words"), [
    (parse_axis("plant.m_tip=-0.1:0.05:2"), "--axis plant.m_tip=-0.1:0.05: at its end plant.m_tip = -0.1"),
    (parse_scale("actuator=plant.tau_min,plant.tau_max:0.1:1e7"), "--scale actuator=0.1:1e+07"),
])
def test_an_axis_leaving_the_declared_range_is_refused_before_any_run(
        built: Path, tmp_path: Path, axis: Axis, words: str) -> None:
    """The FMU would refuse those points at initialisation: counted as diverged, they would
    draw the declared range as a boundary of the controller."""
    config = RobustnessConfig([built / "ssp" / "example1-atsmc.ssp"], [axis], stop_time=1.0)
    with pytest.raises(SetupError, match="outside the range its FMU declares") as refused:
        run_robustness(config, out=tmp_path / "map", workers=1)
    assert words in str(refused.value)
    assert not (tmp_path / "map" / "runs.jsonl").exists()


def test_example_2_limits_are_the_actuator_s() -> None:
    """Where the robust archives do not track in Example 2, the actuator cannot: the hub torque
    that makes theta follow r = sin(omega t) exactly, on the linearised link of the dense
    reference model (tests/plant_reference.py, independent of the FMU's equations) plus
    Example 2's disturbance torque (1/g0) (cos t + 3 sin r), over 60 s. At 3.3 rad/s it peaks
    above the 2 N.m bound (2.09), at 2.9 rad/s it stays below (1.62); at 1 rad/s it takes 96 %
    of the 0.2 x actuator's 0.4 N.m (docs/robustness.md#the-transient-profile)."""
    from plant_reference import ReferencePlant

    plant = ReferencePlant(d_cos=1.0, d_sin=3.0, tau_min=-2.5, tau_max=2.0)
    t = np.linspace(0.0, 60.0, 600001)

    def peak_torque(omega: float) -> float:
        modes = np.linalg.solve(plant.K + 1j * omega * plant.D - omega**2 * plant.M,
                                omega**2 * plant.h)
        torque = -omega**2 * (plant.J_t + plant.h @ modes)  # per rad of theta
        disturbance = (np.cos(t) + 3.0 * np.sin(np.sin(omega * t))) / plant.g0
        return float(np.abs(np.real(torque * np.exp(1j * omega * t)) - disturbance).max())

    assert peak_torque(3.3) > 2.0 * 1.04 and peak_torque(2.9) < 2.0 * 0.82
    assert 0.95 * 0.4 < peak_torque(1.0) < 0.4
