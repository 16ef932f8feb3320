"""Control laws of the NESO-ATSMC controller and the model that combines them with the observer.

Pure Python (standard library only): shipped inside NesoAtsmcController.fmu as a top-level
module; the FMU adapter and the tests call it directly. Sources: the paper's section III
(eqs. 12-17 and 27-33) and Tables 1-2, with the readings of design/controller.md.

Notation (n = 2, all laws)
--------------------------
Plant model: x1' = x2, x2' = Omega + g0 sat(u) with Omega the lumped disturbance (the extended
state x3 of eq. 9) and g0 = 1/M_r*(0) the nominal input gain. The observer (neso_observer)
gives x1_hat, x2_hat and Omega_hat = x3_hat. Errors::

    e1 = y - r        the MEASURED hub angle y, not x1_hat: y is the exact, freshest
                      information at the communication point, whereas x1_hat is a filtered
                      estimate (the sampled observer moves it only the fraction
                      1 - e^(-3h/delta) of the way to y: 0.45 at h = 1 ms, delta = 0.005).
                      The output e = y - r is the same e1. (Law 4, the ADRC baseline, follows
                      Gao's form and uses x1_hat, as specified.)
    e2 = x2_hat - dr  the velocity comes from the observer: only y is measured.

x1_hat, x2_hat and Omega_hat at t are the observer's estimates at t, already corrected with
y(t) for the default sampled observer (see neso_observer).

phi(x) = |x|^(q/p) sgn x is the real odd root the paper writes x^(q/p) (q, p odd); sgn 0 = 0.
The controller knows neither the saturation bounds nor Omega: the observer is fed the torque
u_obs = u (commanded, default) or the measured applied torque (``use_measured_torque = 1``).
With the commanded u the observer sees the saturation deficit g0 (sat u - u) as part of
Omega, which is what the paper's eq. (2) "sat(u) = u + Delta u" intends; with the measured
torque Omega_hat estimates the plant's Omega itself and the cancellation cannot wind up.

Sampled data: ``output(t, ...)`` is a pure function of the inputs at t and the state;
``advance(t, h, ...)`` integrates every internal ODE (observer, integrals, adaptation, law 2's
u_s) across [t, t + h] with the inputs and the u of ``output`` at t held (zero-order hold).
The law states are integrated with the integrand at t (rectangle rule): that is the
zero-order hold of their inputs, and it keeps theta_hat monotone.

Law 1: ATSMC, eqs. (12), (16), (17) (controller.md section 2)
-------------------------------------------------------------
One (q, p) pair for both exponents (the Tables give one)::

    s = lambda e2 + int( beta2 phi(e2) + beta1 phi(e1) ) dt
    u = -(lambda g0)^-1 { lambda (Omega_hat - r'') + beta2 phi(e2) + beta1 phi(e1)
                          + theta_hat sgn s + K |s|^z sgn s + eta int sgn s dt }
    theta_hat' = zeta |s|,  theta_hat(0) = theta_hat0 (Table 1: theta = 5)

Then s' = lambda (Omega - Omega_hat) - theta_hat sgn s - K |s|^z sgn s - eta int sgn s dt.
Table 1 gives ell = 1 but no zeta; the paper ties them (0 < zeta < 1 "therefore ell >= 1"),
so zeta defaults to 1/ell = 1 (law 1 uses zeta, law 2 uses 1/ell, eq. 31). The law switches
at every step by about 2 (theta_hat + K |s|^z)/(lambda g0): it chatters, as the paper's
Fig. 5 shows.

Default lambda = 2, not Table 1's 0.1. With q/p = 1/9, phi is almost a sign function, so on
s = 0 the law demands e2' = -(beta1 phi(e1) + beta2 phi(e2))/lambda, up to (beta1 + beta2)/
lambda = 300 rad/s2 (still 100 rad/s2 at |e1| = 3e-4 rad), i.e. |u| up to about (beta1 + beta2
+ theta_hat + K)/(lambda g0) = 50 N m, while the actuator gives +10/-10.5 N m (100 rad/s2 at
g0 = 9.97). The sliding mode is then infeasible, the integrals of s wind up and the loop
diverges: measured on the double integrator with Example 1's saturation (also from x(0) =
r(0), also at a 0.1 ms step) and on the flexible plant even without saturation (the ±25 N m
switching excites the modes). lambda = 2 divides every demand by 20: |u| <= 5.7 N m in
Example 1, RMS e = 2e-5 rad on the flexible plant. (lambda = 1 still saturates and diverges
on the flexible plant; 1.5 works, 5e-4 rad.) Table 1's lambda suits a plant with a twenty times
larger g0 (compare the rig preset of design/plant.md, g0 = 477).

Law 2: chattering-free integral ATSMC, eqs. (27)-(33) (controller.md section 3)
-------------------------------------------------------------------------------
Surface (27) with the odd root regularised by Han's fal (see step 5)::

    s = kp e1 + ki int F(e1) dt + kd e1',    F(e) = fal(e, q/p, cf_eps)

Derivation, n = 2, true errors first (e1' = e2, e2' = Omega + g0 u - r'' while unsaturated;
the saturation deficit is part of Omega as in eq. 2):

1. s'  = kp e2 + ki F(e1) + kd (Omega + g0 u - r'').
2. s'' = kp e2' + ki F'(e1) e2 + kd (Omega' - r''') + kd g0 u' =: T + kd g0 u'.
   Eq. (32) adds b s' to both sides: s'' + b s' = (T + b s') + kd g0 u'.
3. Eq. (28) chooses kd g0 u' = -{(T + b s') - b s' + b_d s' + theta_hat sgn s'
   + m1 |s'| sgn s' + m2 |s'|^alpha sgn s'}. The paper's b s' and -b s' cancel identically,
   so b has no effect on the ideal loop. We read b as the designer's optional extra damping
   b_d of s' (the only role a coefficient there can have) and call that parameter ``b``:
   the closed loop is
       s'' + b s' = -theta_hat sgn s' - m1 |s'| sgn s' - m2 |s'|^alpha sgn s' + (disturbance),
   which for the default b = 0 is exactly eq. (33). (b > 0 is the same as m1 + b, since
   m1 |s'| sgn s' = m1 s'.) theta_hat' = |s'| / ell (eq. 31), theta_hat(0) = theta_hat0.
4. Implementable form. T needs Omega, Omega', r''' (no input carries r''') and F'(e1): all
   but F' are unknown, and T - kd g0 u' is an exact time derivative. So split u = u_eq + u_s
   as eqs. (29)-(30) do and take u_eq as the exact antiderivative of the T-part of u', with
   the estimates in place of the unknowns:
       u_eq = -(kd g0)^-1 { kp e2 + ki F(e1) + kd (Omega_hat - r'') }
       u_s' = -(kd g0)^-1 { b s'_hat + theta_hat sgn s'_hat + m1 |s'_hat| sgn s'_hat
                            + m2 |s'_hat|^alpha sgn s'_hat },     s'_hat = kd g0 u_s
   s'_hat is step 1's s' with Omega_hat for Omega: substituting u_eq leaves s'_hat = kd g0 u_s.
   The true s' = kd g0 u_s + kd (Omega - Omega_hat), and with x2_hat' = Omega_hat + g0 u +
   g2(.) the loop is eq. (33) with the disturbance terms kp (Omega - Omega_hat - g2(.))
   + kd (Omega' - Omega_hat') in place of kp d + kd d'. Eq. (30)'s extra "(kp g + kd g')
   u_s" term is not needed: e2 from the observer is differentiated exactly in u_eq.
   u is continuous: u_eq is a continuous function of continuous signals (F is Lipschitz, the
   observer state and r'' are continuous), and u_s is the integrated state (u_s(0) = cf_u0 -
   u_eq(0), so u starts at cf_u0 = 0: the actuator at rest). u_s reaches 0 in finite time
   (the reaching phase of s'), and there it stays: the scalar ODE is integrated with its
   linear part implicit (stable at any h) and a zero crossing within a step ends at 0, which
   is the exact (Filippov) behaviour of sgn at u_s = 0, so no discrete chattering is left.
5. Why fal: the paper's e1^(q/p) (q/p = 1/9) has an infinite slope at 0, so F'(e1) in T (or,
   equivalently, the jump of ki e1^(q/p) / (kd g0) across e1 = 0 in u_eq) is singular: u would
   be continuous but not Lipschitz and a sampled loop limit-cycles around e1 = 0. fal keeps
   |e1|^(q/p) sgn e1 outside |e1| <= cf_eps and is linear (slope cf_eps^(q/p - 1)) inside,
   which bounds the sliding dynamics' local stiffness ki F' / kd. cf_eps is chosen so that
   the linearised sliding dynamics kd e'' + kp e' + ki cf_eps^(q/p-1) e = 0 stay well below
   the observer's 1/delta = 200 rad/s: cf_eps = 0.02 rad gives e'' + 100 e' + 6460 e = 0,
   poles -50 +- 63j (80 rad/s). Measured on Example 1 (flexible plant, 1 ms): cf_eps = 0.01,
   0.02, 0.05, 0.1, 0.2 rad give RMS e (5-20 s) = 4.6e-5, 8.7e-5, 2.0e-4, 3.5e-4, 5.1e-4 rad
   and max |u| = 9.1, 6.1, 3.6, 2.4, 1.5 N m: 0.02 is the smallest that keeps u well inside
   the +10/-10.5 N m saturation. The loop's fastest pole kp/kd = 100 rad/s (Table 1) limits
   the communication step: 10 ms still works (RMS e 1.0e-4), 20 ms does not.

Law 3: adaptive super-twisting terminal SMC, a RECONSTRUCTION of ref. [1] (controller.md 4)
-------------------------------------------------------------------------------------------
M.-C. Pai (Int. J. Dyn. Control 8, 2020) is not available here; this is a faithful member of
that family, not Pai's exact law. Nonsingular terminal surface (Feng, Yu & Man 2002) with
gamma = st_p / st_q, 1 < gamma < 2::

    s = e1 + (1/c) |e2|^gamma sgn e2
    u = g0^-1 { r'' - (c / gamma) |e2|^(2 - gamma) sgn e2 + v }      (nominal model x'' = g0 u)
    v = -a |s|^(1/2) sgn s + w,   w' = -(b_st / 2) sgn s,   b_st = 2 st_eps a

so that s' = (gamma / c) |e2|^(gamma - 1) (v + Omega): no singularity (2 - gamma > 0) and no
Omega_hat (the disturbance is left to the super-twisting integral w; velocity is x2_hat since
only y is measured). The gain a adapts as in Shtessel, Taleb & Plestan (Automatica 48, 2012):
a' = st_omega sgn(|s| - st_mu), i.e. up at rate st_omega while |s| > st_mu and down inside,
never below st_a_min; a(0) = st_a0. The output theta_hat reports a.

Gains (not in the paper): the smallest RMS e of a sweep on Example 1 (flexible plant, 1 ms
step) over c in 3..20, a0 in 10..20, st_omega in 20..100, st_mu in 2e-4..1e-2, st_eps in
0.25..3: c = 5, gamma = 5/3, a0 = 10, a_min = 1, st_omega = 20, st_mu = 2e-4, st_eps = 0.25
give RMS e = 2.2e-4 rad with |u| <= 1 N m, against 8.7e-5 for law 2: a fair competitor whose
only handicap is the one of its design, no disturbance estimate.

Law 4: linear ADRC (Gao's bandwidth tuning, beyond the paper)
-------------------------------------------------------------
u = (wc^2 (r - x1_hat) + 2 wc (dr - x2_hat) + r'' - Omega_hat) / g0: with a perfect observer
the error obeys e'' + 2 wc e' + wc^2 e = 0 (double pole at -wc). s and theta_hat report 0.
Default wc = 20 rad/s, 10 times below the observer: on Example 1's flexible plant wc = 10,
15, 20 give RMS e = 7.5e-3, 6.7e-3, 4.6e-3 rad and wc >= 25 destabilises the 49.7 rad/s mode.

Law 5: PID (beyond the paper)
-----------------------------
u = -(pid_kp e + pid_ki int e dt + pid_kd e'), e = y - r, with e' = x2_hat - dr: the
observer's velocity is the derivative filter (a model-based, third-order filtered derivative
of y with bandwidth 1/delta; no extra filter). Anti-windup by conditional integration: the
integral is frozen while |u| >= pid_u_limit and integrating would increase |u|. s and
theta_hat report 0. No feedforward of r'' and no Omega_hat: the textbook PID users know.
Default gains place the rigid closed loop at (s + 10)^3 for g0 = 9.97 (kp = 3 wc^2 / g0,
ki = wc^3 / g0, kd = 3 wc / g0, wc = 10); faster placements excite the flexible modes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import neso_observer

INF = math.inf


@dataclass(frozen=True)
class ParameterSpec:
    """One controller parameter: name, default, unit, description and allowed range.

    The range is [minimum, maximum] with open or closed ends (``min_open``, ``max_open``);
    ``integer`` parameters must hold an integral value, ``odd`` ones an odd one. ``rule`` is
    the sentence an error message gives (cross-parameter conditions are stated there too).
    """

    name: str
    default: float
    unit: str
    description: str
    minimum: float = -INF
    maximum: float = INF
    min_open: bool = False
    max_open: bool = False
    integer: bool = False
    odd: bool = False
    rule: str = ""

    @property
    def range_text(self) -> str:
        """The allowed range as interval text, e.g. "(0, inf)" or "1..5"."""
        if self.integer and math.isfinite(self.minimum) and math.isfinite(self.maximum):
            return f"{_fmt(self.minimum)}..{_fmt(self.maximum)}"
        lo = "(" if self.min_open or not math.isfinite(self.minimum) else "["
        hi = ")" if self.max_open or not math.isfinite(self.maximum) else "]"
        return f"{lo}{_fmt(self.minimum)}, {_fmt(self.maximum)}{hi}"

    def allowed(self) -> str:
        """What the parameter must be, in words (the rule, else the interval)."""
        return self.rule or f"{self.name} must be in {self.range_text}"


def _fmt(value: object) -> str:
    """A number as a user writes it: 2 for 2.0, 0.1 for 0.1, inf for infinity."""
    if isinstance(value, bool):
        return str(int(value))
    if isinstance(value, float):
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        if value.is_integer() and abs(value) < 1e15:
            return str(int(value))
        return repr(value)
    return str(value)


def _positive(name: str, default: float, unit: str, description: str) -> ParameterSpec:
    return ParameterSpec(name, default, unit, description, 0.0, INF, min_open=True,
                         rule=f"{name} must be > 0")


def _nonnegative(name: str, default: float, unit: str, description: str) -> ParameterSpec:
    return ParameterSpec(name, default, unit, description, 0.0, INF, rule=f"{name} must be >= 0")


def _any(name: str, default: float, unit: str, description: str) -> ParameterSpec:
    return ParameterSpec(name, default, unit, description, rule=f"{name} must be finite")


_PQ_RULE = "q and p must be positive odd integers with q < p"
_ST_PQ_RULE = "st_q and st_p must be positive odd integers with 1 < st_p/st_q < 2"

#: Every parameter of the controller, in the order the FMU declares them. Defaults: Table 1
#: (Example 1) for the paper's names (except lambda, see the module docstring), documented
#: choices for the rest. Units of gains that multiply fractional powers |e|^(q/p) are written
#: as for q/p = 1.
PARAMETER_SPECS: tuple[ParameterSpec, ...] = (
    ParameterSpec("law", 1, "1",
                  "Control law: 1 = ATSMC eq. 17, 2 = chattering-free integral ATSMC eq. 28, "
                  "3 = adaptive super-twisting TSMC (ref. [1], reconstructed), 4 = linear ADRC, "
                  "5 = PID", 1, 5, integer=True, rule="law must be an integer in 1..5"),
    ParameterSpec("observer", 1, "1",
                  "Observer functions: 1 = linear (Gao), 2 = Han's fal, 3 = Guo-Zhao",
                  1, 3, integer=True, rule="observer must be an integer in 1..3"),
    ParameterSpec("use_measured_torque", 0, "1",
                  "1: the observer uses the measured applied torque tau_applied; 0: the "
                  "commanded u", 0, 1, integer=True,
                  rule="use_measured_torque must be 0 or 1"),
    _positive("g0", 9.970, "1/(kg.m2)",
              "Nominal input gain 1/M_r*(0) (9.970 for the default plant)"),
    _positive("delta", 0.005, "s",
              "Observer time scale: linear ESO poles at -1/delta (0.005..0.01 for the default "
              "plant; 0.005 places them at 200 rad/s, 4x the 49.7 rad/s flexible mode)"),
    ParameterSpec("obs_discretization", 1, "1",
                  "Observer across a step: 1 = current discrete ESO (poles e^(-h/delta)), "
                  "2 = continuous ODE integrated with y held", 1, 2, integer=True,
                  rule="obs_discretization must be 1 or 2"),
    ParameterSpec("fal_a1", 1.0, "1", "fal exponent a1 (observer 2)", 0.0, 1.0, min_open=True,
                  rule="fal_a1 must be in (0, 1]"),
    ParameterSpec("fal_a2", 0.5, "1", "fal exponent a2 (observer 2)", 0.0, 1.0, min_open=True,
                  rule="fal_a2 must be in (0, 1]"),
    ParameterSpec("fal_a3", 0.25, "1", "fal exponent a3 (observer 2)", 0.0, 1.0, min_open=True,
                  rule="fal_a3 must be in (0, 1]"),
    _positive("fal_eps", 1.0, "1",
              "fal linear zone in the scaled error (y - x1_hat)/delta^2 (observer 2)"),
    _nonnegative("gz_amplitude", 0.25, "1",
                 "Bound A of Guo-Zhao's phi(r) = A sin r, |r| <= pi/2 (observer 3)"),
    _any("x2_hat0", 1.0, "rad/s",
         "Initial velocity estimate (Example 1: theta'(0) = 1)"),
    _any("Omega_hat0", 1.0, "rad/s2",
         "Initial disturbance estimate (Example 1: x3(0) = 1)"),
    # Table 1, Example 1
    _positive("kp", 15.0, "1", "Law 2 surface gain kp (Table 1)"),
    _positive("ki", 30.0, "1/s", "Law 2 surface gain ki (Table 1)"),
    _positive("kd", 0.15, "s", "Law 2 surface gain kd (Table 1)"),
    ParameterSpec("p", 9, "1", "Exponent denominator: q/p (Table 1)", 1, INF, integer=True,
                  odd=True, rule=_PQ_RULE),
    ParameterSpec("q", 1, "1", "Exponent numerator: q/p (Table 1)", 1, INF, integer=True,
                  odd=True, rule=_PQ_RULE),
    _positive("beta1", 25.0, "1/s", "Law 1 gain beta1 (Table 1)"),
    _positive("beta2", 5.0, "1", "Law 1 gain beta2 (Table 1)"),
    _positive("K", 15.0, "1", "Law 1 reaching gain K (Table 1)"),
    _positive("eta", 4.0, "1/s", "Law 1 integral switching gain eta (Table 1)"),
    _positive("m1", 4.0, "1/s", "Law 2 gain m1 (Table 1)"),
    _positive("m2", 0.8, "1", "Law 2 gain m2 (Table 1)"),
    ParameterSpec("alpha", 0.1, "1", "Law 2 exponent alpha (Table 1)", 0.0, 1.0,
                  min_open=True, max_open=True, rule="alpha must be in (0, 1)"),
    _positive("ell", 1.0, "1", "Law 2 adaptation: theta_hat' = |s'|/ell (Table 1)"),
    _positive("lambda", 2.0, "s",
              "Law 1 surface gain lambda (Table 1: 0.1, infeasible with g0 = 9.97 and the "
              "+10/-10.5 N m saturation; see the module docstring)"),
    _nonnegative("theta_hat0", 5.0, "1", "Initial adaptive gain theta_hat(0) (Table 1: 5)"),
    ParameterSpec("z", 0.1, "1", "Law 1 reaching exponent z (Table 1)", 0.0, 1.0,
                  min_open=True, rule="z must be in (0, 1]"),
    _positive("zeta", 1.0, "1", "Law 1 adaptation: theta_hat' = zeta |s| (default 1/ell)"),
    # law 2 additions
    _nonnegative("b", 0.0, "1/s",
                 "Law 2: extra damping b of s' (s'' + b s' = eq. 33); the paper's b cancels, "
                 "0 gives eq. 33 exactly"),
    _positive("cf_eps", 0.02, "rad",
              "Law 2: linear zone of fal(e1, q/p, cf_eps) regularising e1^(q/p)"),
    _any("cf_u0", 0.0, "N.m", "Law 2: initial torque u(0) (u is a state)"),
    # law 3
    _positive("st_c", 5.0, "1",
              "Law 3: terminal surface s = e1 + |e2|^gamma sgn e2 / c (c in rad^(gamma-1)/"
              "s^gamma, gamma = st_p/st_q)"),
    ParameterSpec("st_p", 5, "1", "Law 3 exponent numerator (gamma = st_p/st_q)", 1, INF,
                  integer=True, odd=True, rule=_ST_PQ_RULE),
    ParameterSpec("st_q", 3, "1", "Law 3 exponent denominator", 1, INF, integer=True,
                  odd=True, rule=_ST_PQ_RULE),
    _positive("st_a0", 10.0, "rad^0.5/s2", "Law 3: initial super-twisting gain a(0)"),
    _positive("st_a_min", 1.0, "rad^0.5/s2", "Law 3: floor of the adaptive gain a"),
    _nonnegative("st_omega", 20.0, "rad^0.5/s3", "Law 3: adaptation rate of a"),
    _positive("st_mu", 2e-4, "rad", "Law 3: boundary |s| = mu of the gain adaptation"),
    _positive("st_eps", 0.25, "rad^0.5/s", "Law 3: b = 2 eps a (Shtessel et al.)"),
    # law 4
    _positive("adrc_wc", 5.0, "rad/s",
              "Law 4: controller bandwidth wc (double pole at -wc); 5 rad/s stays below the "
              "first flexible mode (10 rad/s): at 20 rad/s Example 1 tracks 2x worse and the "
              "tip swings 6x more, and Example 2's 2 N.m actuator winds up and diverges"),
    # law 5
    _nonnegative("pid_kp", 30.0, "N.m/rad", "Law 5: proportional gain"),
    _nonnegative("pid_ki", 100.0, "N.m/(rad.s)", "Law 5: integral gain"),
    _nonnegative("pid_kd", 3.0, "N.m.s/rad", "Law 5: derivative gain"),
    _positive("pid_u_limit", 10.0, "N.m",
              "Law 5: conditional integration stops while |u| >= pid_u_limit"),
)

#: name -> spec, and name -> default.
SPECS_BY_NAME: dict[str, ParameterSpec] = {spec.name: spec for spec in PARAMETER_SPECS}
DEFAULTS: dict[str, float] = {spec.name: spec.default for spec in PARAMETER_SPECS}


def _as_number(value: object) -> float | None:
    """value as a float, or None if it is not a real number (bools count as 0/1)."""
    if isinstance(value, (int, float)):
        return float(value)
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None


def validate_parameters(values: dict) -> list[str]:
    """One message per bad parameter, naming it, its value and its allowed range.

    Missing names take their defaults; unknown names are errors (a misspelt gain would
    otherwise be ignored silently). NaN and infinities are rejected everywhere. Cross rules:
    q < p (both odd), 1 < st_p/st_q < 2 (both odd).
    An empty list means valid.
    """
    problems: list[str] = []
    merged = dict(DEFAULTS)
    for name, value in values.items():
        if name not in SPECS_BY_NAME:
            problems.append(
                f"unknown parameter {name} = {_fmt(value)}: not a NesoAtsmcController parameter"
            )
            continue
        merged[name] = value
    numbers: dict[str, float] = {}
    for spec in PARAMETER_SPECS:
        raw = merged[spec.name]
        x = _as_number(raw)
        if x is None:
            problems.append(f"parameter {spec.name} = {raw!r} is not a number: {spec.allowed()}")
            continue
        if not math.isfinite(x):
            problems.append(f"parameter {spec.name} = {_fmt(x)} is not finite: {spec.allowed()}")
            continue
        bad = x < spec.minimum or x > spec.maximum
        bad = bad or (spec.min_open and x == spec.minimum) or (spec.max_open and x == spec.maximum)
        bad = bad or (spec.integer and not x.is_integer())
        bad = bad or (spec.odd and x.is_integer() and int(x) % 2 == 0)
        if bad:
            problems.append(f"parameter {spec.name} = {_fmt(x)} is out of range: {spec.allowed()}")
        else:
            numbers[spec.name] = x
    if "p" in numbers and "q" in numbers and numbers["q"] >= numbers["p"]:
        problems.append(f"parameter q = {_fmt(numbers['q'])} is out of range: {_PQ_RULE} "
                        f"(p = {_fmt(numbers['p'])})")
    if "st_p" in numbers and "st_q" in numbers:
        ratio = numbers["st_p"] / numbers["st_q"]
        if not 1.0 < ratio < 2.0:
            problems.append(f"parameter st_p = {_fmt(numbers['st_p'])} is out of range: "
                            f"{_ST_PQ_RULE} (st_q = {_fmt(numbers['st_q'])})")
    return problems


def _sgn(x: float) -> float:
    """sgn x with sgn 0 = 0."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


def _spow(x: float, a: float) -> float:
    """|x|^a sgn x (the real odd root for a = q/p)."""
    if x > 0.0:
        return x**a
    if x < 0.0:
        return -((-x) ** a)
    return 0.0


#: Keys of get_state(), in a fixed order. For the default sampled observer (x1_hat, x2_hat,
#: Omega_hat) here are the observer's prediction at the current point, before y corrects it.
STATE_KEYS: tuple[str, ...] = (
    "x1_hat", "x2_hat", "Omega_hat", "obs_h_last", "theta_hat", "int_s", "int_sgn_s",
    "int_F_e1", "u_s", "u_s_started", "st_w", "st_a", "pid_int",
)


class NesoAtsmcModel:
    """Observer + one of the five laws, as a sampled-data controller.

    ``values``: parameters by name (missing ones take PARAMETER_SPECS' defaults); raises
    ValueError listing every problem of ``validate_parameters``. Call ``initialize`` first,
    then at each communication point ``output`` (pure) and ``advance`` (integrates across
    the step). Outputs: (u, e, s, x1_hat, x2_hat, Omega_hat, theta_hat).
    """

    def __init__(self, values: dict) -> None:
        problems = validate_parameters(values)
        if problems:
            raise ValueError("; ".join(problems))
        p = {name: float(v) for name, v in {**DEFAULTS, **values}.items()}
        self.parameters: dict[str, float] = p
        self.law = int(p["law"])
        self.use_measured_torque = int(p["use_measured_torque"]) == 1
        self.g0 = p["g0"]
        self.observer = neso_observer.NesoObserver(
            p["g0"], p["delta"], int(p["observer"]),
            (p["fal_a1"], p["fal_a2"], p["fal_a3"]), p["fal_eps"], p["gz_amplitude"],
            int(p["obs_discretization"]),
        )
        self.qp = p["q"] / p["p"]
        # law 1
        self.lam = p["lambda"]
        self.inv_lam_g0 = 1.0 / (p["lambda"] * p["g0"])
        self.beta1, self.beta2 = p["beta1"], p["beta2"]
        self.K, self.z, self.eta, self.zeta = p["K"], p["z"], p["eta"], p["zeta"]
        # law 2
        self.kp, self.ki, self.kd = p["kp"], p["ki"], p["kd"]
        self.kd_g0 = p["kd"] * p["g0"]
        self.m1, self.m2, self.alpha = p["m1"], p["m2"], p["alpha"]
        self.inv_ell = 1.0 / p["ell"]
        self.b, self.cf_eps, self.cf_u0 = p["b"], p["cf_eps"], p["cf_u0"]
        # law 3
        self.st_c = p["st_c"]
        self.st_gamma = p["st_p"] / p["st_q"]
        self.st_a_min, self.st_omega = p["st_a_min"], p["st_omega"]
        self.st_mu, self.st_eps = p["st_mu"], p["st_eps"]
        # law 4, 5
        self.wc = p["adrc_wc"]
        self.pid_kp, self.pid_ki, self.pid_kd = p["pid_kp"], p["pid_ki"], p["pid_kd"]
        self.pid_u_limit = p["pid_u_limit"]
        self._compute = {
            1: self._law1, 2: self._law2, 3: self._law3, 4: self._law4, 5: self._law5,
        }[self.law]
        self._update = {
            1: self._advance_law1, 2: self._advance_law2, 3: self._advance_law3,
            4: self._advance_law4, 5: self._advance_law5,
        }[self.law]
        self.initialize(0.0, 0.0)

    # -- state -------------------------------------------------------------------------------
    def initialize(self, t0: float, y0: float) -> None:
        """Set the state at t0: x1_hat = y0, x2_hat = x2_hat0, Omega_hat = Omega_hat0,
        theta_hat = theta_hat0, integrals and w zero, a = st_a0, law 2's u_s pending (set at
        the first step so that u(t0) = cf_u0). t0 is not needed: every law is time-invariant."""
        p = self.parameters
        self._last_terms = None
        self.observer.reset(y0, p["x2_hat0"], p["Omega_hat0"], 0.0)
        self.theta_hat = p["theta_hat0"]
        self.int_s = 0.0
        self.int_sgn_s = 0.0
        self.int_F_e1 = 0.0
        self.u_s = 0.0
        self.u_s_started = 0.0
        self.st_w = 0.0
        self.st_a = p["st_a0"]
        self.pid_int = 0.0

    def get_state(self) -> dict[str, float]:
        """The whole internal state as a JSON-serialisable dict of floats (keys STATE_KEYS)."""
        obs = self.observer
        return {
            "x1_hat": obs.x1, "x2_hat": obs.x2, "Omega_hat": obs.x3, "obs_h_last": obs.h_last,
            "theta_hat": self.theta_hat, "int_s": self.int_s, "int_sgn_s": self.int_sgn_s,
            "int_F_e1": self.int_F_e1, "u_s": self.u_s, "u_s_started": self.u_s_started,
            "st_w": self.st_w, "st_a": self.st_a, "pid_int": self.pid_int,
        }

    def set_state(self, state: dict[str, float]) -> None:
        """Restore a state of get_state(); stepping on then reproduces results bit for bit."""
        missing = [k for k in STATE_KEYS if k not in state]
        if missing:
            raise ValueError(f"controller state lacks {', '.join(missing)}")
        values = {k: float(state[k]) for k in STATE_KEYS}
        bad = [k for k, v in values.items() if not math.isfinite(v)]
        if bad:
            raise ValueError(f"controller state has non-finite {', '.join(bad)}")
        self._last_terms = None
        self.observer.reset(values["x1_hat"], values["x2_hat"], values["Omega_hat"],
                            values["obs_h_last"])
        self.theta_hat = values["theta_hat"]
        self.int_s = values["int_s"]
        self.int_sgn_s = values["int_sgn_s"]
        self.int_F_e1 = values["int_F_e1"]
        self.u_s = values["u_s"]
        self.u_s_started = values["u_s_started"]
        self.st_w = values["st_w"]
        self.st_a = values["st_a"]
        self.pid_int = values["pid_int"]

    # -- the sampled-data interface ------------------------------------------------------------
    def output(
        self, t: float, y: float, r: float, dr: float, ddr: float, tau_measured: float
    ) -> tuple[float, float, float, float, float, float, float]:
        """(u, e, s, x1_hat, x2_hat, Omega_hat, theta_hat) at the communication point t.

        A pure function of the inputs and the state (direct feedthrough of y, r, dr, ddr; the
        sampled observer's estimates also depend on y): calling it again gives the same
        values and changes nothing. tau_measured is used by the observer only (``advance``).
        """
        x1, x2, x3 = self.observer.estimates(y)
        terms = self._compute(y, r, dr, ddr, x1, x2, x3)
        # advance() at the same inputs (a Gauss-Seidel master reads u, then steps) reuses these
        self._last_terms = (y, r, dr, ddr, terms)
        return (terms[0], y - r, terms[1], x1, x2, x3, terms[2])

    def advance(
        self, t: float, h: float, y: float, r: float, dr: float, ddr: float,
        tau_measured: float,
    ) -> None:
        """Integrate observer, integrals and adaptation across [t, t + h], inputs held.

        The torque held across the step is the u that ``output`` gives at t; the observer is
        fed it, or tau_measured (taken as the torque applied across the step) when
        use_measured_torque = 1.
        """
        if h < 0.0:
            raise ValueError(f"controller step h = {h} must be >= 0")
        if h == 0.0:
            return
        last = self._last_terms
        if last is not None and last[0] == y and last[1] == r and last[2] == dr and last[3] == ddr:
            terms = last[4]
        else:
            x1, x2, x3 = self.observer.estimates(y)
            terms = self._compute(y, r, dr, ddr, x1, x2, x3)
        self._last_terms = None  # the state changes below
        self._update(h, terms)
        u_obs = tau_measured if self.use_measured_torque else terms[0]
        self.observer.advance(h, y, u_obs)

    # Each _lawN returns (u, s, adaptive gain, ...terms its _advance_lawN needs).

    # -- law 1: ATSMC (eq. 17) ----------------------------------------------------------------
    def _law1(self, y: float, r: float, dr: float, ddr: float,
              x1: float, x2: float, x3: float) -> tuple:
        e1 = y - r
        e2 = x2 - dr
        integrand = self.beta2 * _spow(e2, self.qp) + self.beta1 * _spow(e1, self.qp)
        s = self.lam * e2 + self.int_s
        sg = _sgn(s)
        u = -self.inv_lam_g0 * (
            self.lam * (x3 - ddr) + integrand + self.theta_hat * sg
            + self.K * abs(s) ** self.z * sg + self.eta * self.int_sgn_s
        )
        return u, s, self.theta_hat, integrand, sg

    def _advance_law1(self, h: float, terms: tuple) -> None:
        _, s, _, integrand, sg = terms
        self.int_s += h * integrand
        self.int_sgn_s += h * sg
        self.theta_hat += h * self.zeta * abs(s)

    # -- law 2: chattering-free integral ATSMC (eqs. 27-33) -------------------------------------
    def _law2(self, y: float, r: float, dr: float, ddr: float,
              x1: float, x2: float, x3: float) -> tuple:
        e1 = y - r
        e2 = x2 - dr
        f1 = neso_observer.fal(e1, self.qp, self.cf_eps)
        s = self.kp * e1 + self.ki * self.int_F_e1 + self.kd * e2
        u_eq = -(self.kp * e2 + self.ki * f1 + self.kd * (x3 - ddr)) / self.kd_g0
        u_s = self.u_s if self.u_s_started else self.cf_u0 - u_eq
        return u_eq + u_s, s, self.theta_hat, f1, u_s

    def _advance_law2(self, h: float, terms: tuple) -> None:
        _, _, _, f1, u_s = terms
        sdot = self.kd_g0 * u_s                       # s'_hat
        self.int_F_e1 += h * f1
        if u_s != 0.0:
            push = (self.theta_hat + self.m2 * abs(sdot) ** self.alpha) / self.kd_g0
            new = (u_s - h * push * _sgn(u_s)) / (1.0 + h * (self.b + self.m1))
            u_s = 0.0 if new * u_s <= 0.0 else new
        self.theta_hat += h * abs(sdot) * self.inv_ell
        self.u_s = u_s
        self.u_s_started = 1.0

    # -- law 3: adaptive super-twisting NTSM (ref. [1], reconstructed) ---------------------------
    def _law3(self, y: float, r: float, dr: float, ddr: float,
              x1: float, x2: float, x3: float) -> tuple:
        e1 = y - r
        e2 = x2 - dr
        gamma = self.st_gamma
        s = e1 + _spow(e2, gamma) / self.st_c
        sg = _sgn(s)
        a = self.st_a
        v = -a * math.sqrt(abs(s)) * sg + self.st_w
        u = (ddr - (self.st_c / gamma) * _spow(e2, 2.0 - gamma) + v) / self.g0
        return u, s, a, sg

    def _advance_law3(self, h: float, terms: tuple) -> None:
        _, s, a, sg = terms
        self.st_w -= h * self.st_eps * a * sg         # w' = -(b/2) sgn s, b = 2 eps a
        a += h * self.st_omega * _sgn(abs(s) - self.st_mu)
        self.st_a = a if a > self.st_a_min else self.st_a_min

    # -- law 4: linear ADRC ---------------------------------------------------------------------
    def _law4(self, y: float, r: float, dr: float, ddr: float,
              x1: float, x2: float, x3: float) -> tuple:
        wc = self.wc
        u = (wc * wc * (r - x1) + 2.0 * wc * (dr - x2) + ddr - x3) / self.g0
        return u, 0.0, 0.0

    def _advance_law4(self, h: float, terms: tuple) -> None:
        return None

    # -- law 5: PID -----------------------------------------------------------------------------
    def _law5(self, y: float, r: float, dr: float, ddr: float,
              x1: float, x2: float, x3: float) -> tuple:
        e = y - r
        u = -(self.pid_kp * e + self.pid_ki * self.pid_int + self.pid_kd * (x2 - dr))
        return u, 0.0, 0.0, e

    def _advance_law5(self, h: float, terms: tuple) -> None:
        u, _, _, e = terms
        if abs(u) >= self.pid_u_limit and e * u < 0.0:
            return                                    # integrating would wind up further
        self.pid_int += h * e
