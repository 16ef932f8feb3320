"""Tests of the controller's pure modules (neso_observer, neso_atsmc_laws): no FMI.

The closed-loop tests run each law on the paper's Example 1 reduced to a double integrator,
x'' = g0 sat(u) + d(x, t), d = 0.1 cos t + 0.3 sin x1, sat = [-10.5, 10] (eq. 41), x(0) =
(1, 1), r = sin t, the controller sampled every 1 ms with its u held, the plant integrated
by RK4 with 4 substeps per step (0.25 ms: the plant is smooth between samples, so this is
exact to ~1e-12 rad). The bounds are the measured values of the current defaults with a
margin of about 1.5x, so that a regression of the law or the observer shows at once.
"""

from __future__ import annotations

import itertools
import json
import math

import neso_atsmc_laws as laws
import neso_observer as nobs
import pytest

G0 = 9.970


def _sat(u: float) -> float:
    return 10.0 if u > 10.0 else (-10.5 if u < -10.5 else u)


def simulate_double_integrator(
    params: dict, stop: float = 20.0, h: float = 1e-3, n_sub: int = 4,
) -> dict[str, list[float]]:
    """Closed loop on x'' = g0 sat(u) + 0.1 cos t + 0.3 sin x1, r = sin t; returns series."""
    model = laws.NesoAtsmcModel(params)
    x1, x2 = 1.0, 1.0
    model.initialize(0.0, x1)
    hs = h / n_sub
    out: dict[str, list[float]] = {"t": [], "e": [], "u": [], "theta_hat": [], "omega_err": []}

    def acc(t: float, pos: float, ua: float) -> float:
        return G0 * ua + 0.1 * math.cos(t) + 0.3 * math.sin(pos)

    for k in range(round(stop / h)):
        t = k * h
        r, dr, ddr = math.sin(t), math.cos(t), -math.sin(t)
        u, e, _s, _x1h, _x2h, omega_hat, theta_hat = model.output(t, x1, r, dr, ddr, 0.0)
        ua = _sat(u)
        out["t"].append(t)
        out["e"].append(e)
        out["u"].append(u)
        out["theta_hat"].append(theta_hat)
        out["omega_err"].append(omega_hat - (0.1 * math.cos(t) + 0.3 * math.sin(x1)))
        model.advance(t, h, x1, r, dr, ddr, ua)
        for j in range(n_sub):
            tj = t + j * hs
            a1 = acc(tj, x1, ua)
            p2, v2 = x1 + 0.5 * hs * x2, x2 + 0.5 * hs * a1
            a2 = acc(tj + 0.5 * hs, p2, ua)
            p3, v3 = x1 + 0.5 * hs * v2, x2 + 0.5 * hs * a2
            a3 = acc(tj + 0.5 * hs, p3, ua)
            p4, v4 = x1 + hs * v3, x2 + hs * a3
            a4 = acc(tj + hs, p4, ua)
            x1 += hs / 6.0 * (x2 + 2.0 * v2 + 2.0 * v3 + v4)
            x2 += hs / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return out


def _rms_after(t: list[float], values: list[float], t_from: float) -> float:
    tail = [v for ti, v in zip(t, values) if ti >= t_from]
    return math.sqrt(sum(v * v for v in tail) / len(tail))


# -- closed loop, each law ------------------------------------------------------------------------

#: RMS of e over 5-20 s: (bound, measured with the defaults at the time of writing).
TRACKING_BOUNDS = {
    1: (1.9e-5, 1.24e-5),  # ATSMC (lambda = 2), chattering-limited
    2: (1.2e-6, 7.4e-7),   # chattering-free integral ATSMC
    3: (2.0e-4, 1.29e-4),  # adaptive super-twisting TSMC (no disturbance estimate)
    4: (2.0e-4, 1.37e-4),  # linear ADRC, wc = 5 rad/s (below the flexible plant's first mode)
    5: (1.4e-3, 9.03e-4),  # PID, closed-loop poles near (s + 10)^3, no feedforward
}


@pytest.mark.parametrize("law", [1, 2, 3, 4, 5])
def test_each_law_tracks_the_double_integrator_with_saturation(law: int) -> None:
    run = simulate_double_integrator({"law": law})
    rms = _rms_after(run["t"], run["e"], 5.0)
    bound, _measured = TRACKING_BOUNDS[law]
    assert rms < bound, f"law {law}: RMS e over 5-20 s = {rms:.3g} rad, bound {bound:.3g}"
    assert all(math.isfinite(u) for u in run["u"])


def test_observer_estimates_the_disturbance_in_closed_loop() -> None:
    # law 2, sampled observer at delta = 0.005: measured 3.0e-3 rad/s2 (the observer's lag
    # 3 delta times |d'| <= 0.4 rad/s3 gives 6e-3 at most).
    run = simulate_double_integrator({"law": 2})
    assert _rms_after(run["t"], run["omega_err"], 5.0) < 5e-3


# -- the observer alone ---------------------------------------------------------------------------

def _observer_x3_error(
    delta: float, h: float, kind: int = nobs.LINEAR, discretization: int = nobs.SAMPLED,
    stop: float = 10.0,
) -> float:
    """Feed y = sin t, u = 0 (so x2 = cos t, x3 = -sin t); RMS of x3_hat - x3 over 5 s .. stop."""
    obs = nobs.NesoObserver(G0, delta, kind, discretization=discretization)
    obs.reset(0.0, 1.0, 0.0)
    sq = 0.0
    count = 0
    for k in range(round(stop / h)):
        t = k * h
        y = math.sin(t)
        _x1, _x2, x3 = obs.estimates(y)
        assert math.isfinite(x3)
        if t >= 5.0:
            sq += (x3 + math.sin(t)) ** 2
            count += 1
        obs.advance(h, y, 0.0)
    return math.sqrt(sq / count)


@pytest.mark.parametrize("kind", [nobs.LINEAR, nobs.FAL, nobs.GUO_ZHAO])
def test_observer_error_shrinks_with_delta(kind: int) -> None:
    # Linear ESO lag: x3 error ~ 3 delta |x3'| / sqrt(2) = 0.021 (delta = 0.01), 0.011, 0.005;
    # measured (linear, h = 1 ms): 2.2e-2, 1.1e-2, 5.4e-3 (fal: the same, its errors stay in
    # the linear zone; Guo-Zhao: 2.4e-2, 1.2e-2, 5.8e-3).
    errors = [_observer_x3_error(d, 1e-3, kind) for d in (0.01, 0.005, 0.0025)]
    assert errors[0] < 0.03
    assert errors[1] < 0.6 * errors[0]
    assert errors[2] < 0.6 * errors[1]


@pytest.mark.parametrize("delta", [0.01, 0.005])
@pytest.mark.parametrize("kind", [nobs.LINEAR, nobs.FAL, nobs.GUO_ZHAO])
def test_observer_is_stable_and_accurate_at_20_ms(delta: float, kind: int) -> None:
    # Sampled observer at h = 20 ms: the poles are e^(-h/delta) = 0.14 and 0.02, close to a
    # deadbeat estimator from three samples; measured x3 error 2.2e-2 (delta = 0.01) and
    # 1.6e-2 (0.005), 2.5e-2 and 1.8e-2 for Guo-Zhao. The held-y observer stays bounded too,
    # but its error is the staircase bias of docs/controller.md, "Observer": 3.4 to 49 rad/s2.
    assert _observer_x3_error(delta, 0.02, kind) < 0.035
    assert _observer_x3_error(delta, 0.02, kind, nobs.HOLD) < 100.0


def test_sampled_observer_is_exact_for_a_parabola_at_any_step() -> None:
    # y = 0.5 a t^2 + v t with u = 0.3 and Omega = a - g0 u constant: the sampled observer's
    # prediction is exact, so the estimates converge to the true state to rounding.
    a, v, u = 2.0, 0.7, 0.3
    for h in (1e-3, 2e-2, 0.1):
        obs = nobs.NesoObserver(G0, 0.005)
        obs.reset(0.0, 0.0, 0.0)
        n = round(2.0 / h)
        for k in range(n):
            t = k * h
            obs.advance(h, 0.5 * a * t * t + v * t, u)
        t = n * h
        _x1, x2, x3 = obs.estimates(0.5 * a * t * t + v * t)
        assert abs(x2 - (a * t + v)) < 1e-7
        assert abs(x3 - (a - G0 * u)) < 1e-5


def test_hold_observer_linear_step_is_the_exact_matrix_exponential() -> None:
    # The closed-form e^{Ah} against RK4 with 1600 substeps per delta (RK4 error ~1e-13).
    for delta, h in ((0.01, 1e-3), (0.005, 0.02)):
        exact = nobs.NesoObserver(G0, delta, discretization=nobs.HOLD)
        fine = nobs.NesoObserver(G0, delta, discretization=nobs.HOLD)
        for obs in (exact, fine):
            obs.reset(0.3, -2.0, 5.0)
        exact.advance(h, 1.0, 0.7)
        fine.advance_rk4(h, 1.0, 0.7, delta / 1600.0)
        for a, b in ((exact.x1, fine.x1), (exact.x2, fine.x2), (exact.x3, fine.x3)):
            assert abs(a - b) <= 1e-9 * max(1.0, abs(b))


def test_fal_and_guo_zhao_functions() -> None:
    assert nobs.fal(0.5, 0.5, 1.0) == pytest.approx(0.5)          # linear zone
    assert nobs.fal(4.0, 0.5, 1.0) == pytest.approx(2.0)
    assert nobs.fal(-4.0, 0.5, 1.0) == pytest.approx(-2.0)
    assert nobs.fal(1e-3, 0.25, 0.01) == pytest.approx(1e-3 * 0.01 ** -0.75)
    assert nobs.guo_zhao_phi(0.3, 0.25) == pytest.approx(0.25 * math.sin(0.3))
    assert nobs.guo_zhao_phi(5.0, 0.25) == 0.25
    assert nobs.guo_zhao_phi(-5.0, 0.25) == -0.25


# -- adaptation and continuity ----------------------------------------------------------------

def test_law1_theta_hat_never_decreases() -> None:
    run = simulate_double_integrator({"law": 1}, stop=5.0)
    th = run["theta_hat"]
    assert th[0] == 5.0
    assert all(b >= a for a, b in itertools.pairwise(th))
    assert th[-1] > th[0]


def _max_step_change(law: int, h: float) -> float:
    u = simulate_double_integrator({"law": law}, stop=6.0, h=h, n_sub=1)["u"]
    return max(abs(b - a) for a, b in itertools.pairwise(u))


def test_law2_u_is_continuous_law1_u_is_not() -> None:
    # Largest |u(t+h) - u(t)| over 6 s: law 2 measured 0.80 (1 ms) and 0.20 N m (0.25 ms),
    # i.e. it scales with h; law 1 measured 2.65 and 2.30 N m: it switches at every step.
    law2_coarse, law2_fine = _max_step_change(2, 1e-3), _max_step_change(2, 2.5e-4)
    law1_coarse, law1_fine = _max_step_change(1, 1e-3), _max_step_change(1, 2.5e-4)
    assert law2_fine < 0.35 * law2_coarse
    assert law1_fine > 0.7 * law1_coarse
    assert law1_fine > 5.0 * law2_fine


# -- purity, state --------------------------------------------------------------------------------

def _drive(model: laws.NesoAtsmcModel, k0: int, k1: int, h: float = 1e-3) -> list[tuple]:
    """Drive the model with a fixed measured signal (no plant) from step k0 to k1."""
    outs = []
    for k in range(k0, k1):
        t = k * h
        y = 1.0 - 0.8 * t + 0.1 * math.sin(7.0 * t)
        r, dr, ddr = math.sin(t), math.cos(t), -math.sin(t)
        out = model.output(t, y, r, dr, ddr, 0.5)
        outs.append(out)
        model.advance(t, h, y, r, dr, ddr, 0.5)
    return outs


@pytest.mark.parametrize("discretization", [nobs.SAMPLED, nobs.HOLD])
@pytest.mark.parametrize("observer", [1, 2, 3])
@pytest.mark.parametrize("law", [1, 2, 3, 4, 5])
def test_state_round_trip_is_bit_exact(law: int, observer: int, discretization: int) -> None:
    params = {"law": law, "observer": observer, "use_measured_torque": law % 2,
              "obs_discretization": discretization}
    a = laws.NesoAtsmcModel(params)
    a.initialize(0.0, 1.0)
    _drive(a, 0, 300)
    saved = json.loads(json.dumps(a.get_state()))
    expected = _drive(a, 300, 600)
    b = laws.NesoAtsmcModel(params)
    b.initialize(0.0, -3.0)
    _drive(b, 0, 17)                      # some other history, then restore
    b.set_state(saved)
    assert _drive(b, 300, 600) == expected
    assert set(saved) == (set(laws.OBSERVER_STATE_KEYS) | set(laws.LAWS[law - 1].law_class.STATE_KEYS)
                          | set(laws.SAFEGUARD_STATE_KEYS))


def test_output_is_pure() -> None:
    model = laws.NesoAtsmcModel({"law": 2})
    model.initialize(0.0, 1.0)
    _drive(model, 0, 50)
    before = model.get_state()
    first = model.output(0.05, 0.9, 0.05, 1.0, -0.05, 0.0)
    assert model.output(0.05, 0.9, 0.05, 1.0, -0.05, 0.0) == first
    assert model.get_state() == before


def test_law2_starts_at_cf_u0() -> None:
    model = laws.NesoAtsmcModel({"law": 2, "cf_u0": 1.5})
    model.initialize(0.0, 1.0)
    assert model.output(0.0, 1.0, 0.0, 1.0, 0.0, 0.0)[0] == pytest.approx(1.5)


# -- parameters ------------------------------------------------------------------------------

def test_defaults_are_valid_and_follow_table_1() -> None:
    assert laws.validate_parameters({}) == []
    assert laws.validate_parameters(dict(laws.DEFAULTS)) == []
    d = laws.DEFAULTS
    table1 = {"kp": 15, "ki": 30, "kd": 0.15, "p": 9, "q": 1, "beta1": 25, "beta2": 5,
              "K": 15, "eta": 4, "m1": 4, "m2": 0.8, "alpha": 0.1, "ell": 1,
              "theta_hat0": 5, "z": 0.1}
    for name, value in table1.items():
        assert d[name] == value, name
    assert d["g0"] == 9.970 and d["Omega_hat0"] == 1.0
    assert len({p.name for p in laws.PARAMETERS}) == len(laws.PARAMETERS)
    for parameter in laws.PARAMETERS:
        assert parameter.description and parameter.allowed()
        assert parameter.unit or parameter.type != "Real" or "[unit: " in parameter.description


def test_law_registry_numbers_the_law_parameter() -> None:
    assert [law.number for law in laws.LAWS] == [1, 2, 3, 4, 5]
    law = laws.PARAMETERS_BY_NAME["law"]
    assert [name for name, _ in law.items] == ["atsmc", "cf-atsmc", "astsmc", "ladrc", "pid"]
    for entry in laws.LAWS:
        model = laws.NesoAtsmcModel({"law": entry.number})
        assert isinstance(model.law, entry.law_class)


@pytest.mark.parametrize(
    ("bad", "name"),
    [
        ({"q": 2}, "q"),
        ({"q": 9}, "q"),                      # q = p
        ({"q": 11}, "q"),                     # q > p
        ({"p": 0}, "p"),
        ({"p": 9.5}, "p"),
        ({"kp": -1.0}, "kp"),
        ({"lambda": 0.0}, "lambda"),
        ({"K": float("nan")}, "K"),
        ({"delta": 0.0}, "delta"),
        ({"delta": float("inf")}, "delta"),
        ({"alpha": 1.0}, "alpha"),
        ({"alpha": 0.0}, "alpha"),
        ({"law": 6}, "law"),
        ({"law": 2.5}, "law"),
        ({"observer": 4}, "observer"),
        ({"use_measured_torque": 2}, "use_measured_torque"),
        ({"st_p": 7, "st_q": 3}, "st_p"),    # p/q > 2
        ({"st_p": 3, "st_q": 3}, "st_p"),    # p/q = 1
        ({"st_q": 4, "st_p": 7}, "st_q"),    # even
        ({"x2_hat0": float("-inf")}, "x2_hat0"),
        ({"gain_typo": 1.0}, "gain_typo"),
        ({"g0": "ten"}, "g0"),
    ],
)
def test_validate_parameters_rejects_and_names(bad: dict, name: str) -> None:
    problems = laws.validate_parameters(bad)
    assert problems, bad
    assert any(f" {name} = " in msg for msg in problems), problems
    with pytest.raises(ValueError, match=name):
        laws.NesoAtsmcModel(bad)


def test_validate_message_names_value_and_range() -> None:
    (msg,) = laws.validate_parameters({"q": 2})
    assert msg.startswith("parameter q = 2 is out of range:")
    assert "q and p must be positive odd integers with q < p" in msg
    (msg,) = laws.validate_parameters({"alpha": 1.5})
    assert msg == "parameter alpha = 1.5 is out of range: alpha must be in (0, 1)"
    (msg,) = laws.validate_parameters({"kd": float("nan")})
    assert "kd = nan is not finite" in msg


@pytest.mark.parametrize("law", [4, 5])
def test_continuous_reading_integrates_the_continuous_law(law: int) -> None:
    """reading = 2 over 10 ms with the inputs held, against scipy's solve_ivp (DOP853, rtol
    1e-12) of the same ODE (linear ESO with the commanded torque, and the law, u recomputed
    continuously): RK4 of order 4. One call of 10 ms takes 6 substeps of delta/3 (1.67 ms),
    ten calls of 1 ms one substep each: the errors scale as (1.67 / 1)^4 = 7.7 (accepted
    5-11: the error's next term; measured 9.7 for law 4), and the finer is below 1e-3
    relative (measured 5e-4 for the observer's transient from x1_hat = 0.1, y = 0.11 rad)."""
    from scipy.integrate import solve_ivp

    y, r, dr, ddr, h = 0.11, 0.1, 0.0, -0.3, 1e-2   # PID: |u| stays below pid_u_limit
    start_values = {"x2_hat0": 0.0, "Omega_hat0": 0.0}

    def final_state(calls: int) -> list[float]:
        model = laws.NesoAtsmcModel({"law": law, "reading": 2, **start_values})
        model.initialize(0.0, 0.1)
        for k in range(calls):
            model.output(k * h / calls, y, r, dr, ddr, 0.0)
            model.advance(k * h / calls, h / calls, y, r, dr, ddr, 0.0)
        state = model.get_state()
        return [state["x1_hat"], state["x2_hat"], state["Omega_hat"]] + (
            [state["pid_int"]] if law == 5 else [])

    p = laws.NesoAtsmcModel({"law": law}).parameters
    delta, g0, wc = p["delta"], p["g0"], p["adrc_wc"]

    def rhs(_t: float, x: list[float]) -> list[float]:
        e = y - x[0]
        if law == 4:
            u = (wc * wc * (r - x[0]) + 2.0 * wc * (dr - x[1]) + ddr - x[2]) / g0
        else:
            u = -(p["pid_kp"] * (y - r) + p["pid_ki"] * x[3] + p["pid_kd"] * (x[1] - dr))
        rates = [x[1] + 3.0 * e / delta, x[2] + 3.0 * e / delta ** 2 + g0 * u, e / delta ** 3]
        assert law == 4 or abs(u) < p["pid_u_limit"]    # no conditional-integration switch
        return rates + ([y - r] if law == 5 else [])

    start = [0.1, 0.0, 0.0] + ([0.0] if law == 5 else [])
    exact = solve_ivp(rhs, (0.0, h), start, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
    coarse, fine = (max(abs(a - b) / max(abs(b), 1e-3) for a, b in zip(final_state(n), exact))
                    for n in (1, 10))
    assert fine < 1e-3
    assert 5.0 < coarse / fine < 11.0


def test_continuous_reading_is_refused_for_the_switching_laws() -> None:
    for law in (1, 2, 3):
        with pytest.raises(ValueError, match="reading = 2 is out of range"):
            laws.NesoAtsmcModel({"law": law, "reading": 2})


# -- the prescribed transient (transient_profile) ---------------------------------------------

def test_transient_profile_meets_its_ends_and_its_derivatives_are_exact() -> None:
    """p starts at (e0, de0, 0) and ends at (0, 0, 0) after D; p' and p'' equal central
    differences of p and p' (step 1e-5 s: truncation ~1e-10 of the values, tolerance 1e-7);
    from t0 + D on the reference passes unchanged, bit for bit."""
    import transient_profile

    profile = transient_profile.TransientProfile(2.0)
    e0, de0, t0 = 0.8, -0.3, 0.5
    profile.start(t0, e0, de0)
    profile.start(t0 + 1.0, 5.0, 5.0)  # started once: a second start changes nothing
    r, dr, ddr = math.sin, math.cos, lambda t: -math.sin(t)

    def p(t: float) -> tuple[float, float, float]:
        got = profile.shaped(t, 9.0, 9.0, r(t), dr(t), ddr(t))
        return got[0] - r(t), got[1] - dr(t), got[2] - ddr(t)

    assert p(t0) == pytest.approx((e0, de0, 0.0), abs=1e-15)
    assert p(t0 + 2.0 - 1e-9) == pytest.approx((0.0, 0.0, 0.0), abs=1e-7)
    assert profile.shaped(t0 + 2.0, 9.0, 9.0, 0.1, 0.2, 0.3) == (0.1, 0.2, 0.3)
    h = 1e-5
    for t in (0.7, 1.2, 1.9, 2.4):
        assert p(t)[1] == pytest.approx((p(t + h)[0] - p(t - h)[0]) / (2 * h), abs=1e-7)
        assert p(t)[2] == pytest.approx((p(t + h)[1] - p(t - h)[1]) / (2 * h), abs=1e-7)


@pytest.mark.parametrize("law", [1, 2])
def test_transient_profile_starts_the_law_on_its_surface(law: int) -> None:
    """With transient_time the law's errors are zero at the start, so its surface s is
    (no reaching phase; law 1's u is then the cancellation -Omega_hat / g0 alone); the output
    e stays y - r. Off (0, the default) the profile changes nothing."""
    values = {"law": law, "x2_hat0": 0.0, "Omega_hat0": 1.0}
    shaped = laws.NesoAtsmcModel({**values, "transient_time": 2.0})
    plain = laws.NesoAtsmcModel(values)
    for model in (shaped, plain):
        model.initialize(0.0, 1.0)
    inputs = (0.0, 1.0, 0.0, 1.0, 0.0, 0.0)  # t, y = 1, r = 0, r' = 1, r'' = 0, tau
    u, e, s = shaped.output(*inputs)[:3]
    assert e == 1.0 and abs(s) < 1e-12 and abs(plain.output(*inputs)[2]) > 0.1
    if law == 1:
        assert u == pytest.approx(-1.0 / G0, rel=1e-12)
    assert laws.NesoAtsmcModel({**values, "transient_time": 0.0}).profile.shaped(
        0.3, 1.0, 1.0, 0.1, 0.2, 0.3) == (0.1, 0.2, 0.3)


def test_transient_time_is_refused_with_the_continuous_reading() -> None:
    """The continuous reading integrates the law with the inputs held: no profile there."""
    problems = laws.validate_parameters({"law": 4, "reading": 2, "transient_time": 1.0})
    assert len(problems) == 1 and "transient_time" in problems[0]
