"""The NESO-ATSMC controller as a sampled-data model: its parameters and observer + law.

Pure Python (standard library only), shipped inside NesoAtsmcController.fmu; the FMU adapter
and the tests call it directly. ``PARAMETERS`` declares every controller parameter once
(defaults: the paper's Table 1, Example 1, except lambda: docs/controller.md, "Law 1");
``NesoAtsmcModel`` composes the observer (neso_observer) with the law the ``law`` parameter
selects (neso_control_laws). Sampled-data semantics: docs/controller.md, "Sampled data".
"""

from __future__ import annotations

import math

import flexcosim_parameters as declared
import neso_control_laws
import neso_observer
import torque_pairing
import transient_profile
from flexcosim_parameters import CrossRule, Parameter, enumeration, nonnegative, positive

LAWS = neso_control_laws.LAWS


def _items(table: dict[int, tuple[str, str]]) -> tuple[tuple[str, str], ...]:
    return tuple(table[number] for number in sorted(table))


def _odd_integer(name: str, default: int, description: str, rule: str) -> Parameter:
    return Parameter(name, default, "1", description, type="Integer", minimum=1, odd=True,
                     rule=rule)


def _finite(name: str, default: float, unit: str, description: str) -> Parameter:
    return Parameter(name, default, unit, description)


#: The readings of the controller (parameter ``reading``): 1 = the digital controller sampled
#: at the communication points (the default; zero-order hold of u is then exact), 2 = the
#: continuous-time law it discretises, integrated within the step.
SAMPLED_READING = 1
CONTINUOUS_READING = 2
READINGS = (
    ("sampled", "digital controller sampled at the communication points: observer and law "
                "discretised, u held across the step (default)"),
    ("continuous", "the continuous-time law it discretises: the continuous observer and the "
                   "law's states integrated by RK4 within the step, u recomputed at every "
                   "stage (laws 4 and 5; obs_discretization is then not used)"),
)
_READING_RULE = ("reading = 2 (continuous) is offered for the laws with continuous right-hand "
                 "sides, 4 (LADRC) and 5 (PID), without anti_windup, predict_held_inputs and "
                 "transient_time (safeguards of the sampled exchange); laws 1-3 switch")

_LAW_ITEMS = tuple((law.suffix, f"{law.name}, {law.description}") for law in LAWS)
_PQ_RULE = "q and p must be positive odd integers with q < p"
_ST_PQ_RULE = "st_q and st_p must be positive odd integers with 1 < st_p/st_q < 2"

#: Every parameter of the controller, in the order the FMU declares them. A gain whose unit
#: depends on a parameter (it multiplies a fractional power |e|^(q/p)) or on the law has no
#: FMI unit; its description gives the unit.
PARAMETERS: tuple[Parameter, ...] = (
    enumeration("law", 1, "Control law", _LAW_ITEMS),
    enumeration("observer", 1, "Observer functions", _items(neso_observer.OBSERVER_KINDS)),
    Parameter("use_measured_torque", False, "",
              "true: the observer uses the measured applied torque tau_applied; false: the "
              "commanded u", type="Boolean", rule="use_measured_torque must be 0 or 1 (false or true)"),
    Parameter("g0", 9.970, "1/(kg.m2)", "Nominal input gain 1/M_r*(0) (9.970 for the default plant)",
              minimum=1e-6, maximum=1e6),
    Parameter("delta", 0.005, "s",
              "Observer time scale: linear ESO poles at -1/delta (0.005..0.01 for the default "
              "plant; 0.005 places them at 200 rad/s, 4x the 49.7 rad/s flexible mode)",
              minimum=1e-5, maximum=1e3),
    enumeration("obs_discretization", 1, "Observer across a step",
                _items(neso_observer.DISCRETIZATIONS)),
    Parameter("fal_a1", 1.0, "1", "fal exponent a1 (observer 2)", minimum=0.0, maximum=1.0,
              min_open=True),
    Parameter("fal_a2", 0.5, "1", "fal exponent a2 (observer 2)", minimum=0.0, maximum=1.0,
              min_open=True),
    Parameter("fal_a3", 0.25, "1", "fal exponent a3 (observer 2)", minimum=0.0, maximum=1.0,
              min_open=True),
    positive("fal_eps", 1.0, "rad/s2",
             "fal linear zone in the scaled error (y - x1_hat)/delta^2 (observer 2)"),
    nonnegative("gz_amplitude", 0.25, "1",
                "Bound A of Guo-Zhao's phi(r) = A sin r, |r| <= pi/2 (observer 3)"),
    _finite("x2_hat0", 1.0, "rad/s", "Initial velocity estimate (Example 1: theta'(0) = 1)"),
    _finite("Omega_hat0", 1.0, "rad/s2", "Initial disturbance estimate (Example 1: x3(0) = 1)"),
    # Table 1, Example 1
    positive("kp", 15.0, "1", "Law 2 surface gain kp (Table 1)"),
    positive("ki", 30.0, "", "Law 2 surface gain ki (Table 1) [unit: rad^(1-q/p)/s]"),
    positive("kd", 0.15, "s", "Law 2 surface gain kd (Table 1)"),
    _odd_integer("p", 9, "Exponent denominator: q/p (Table 1)", _PQ_RULE),
    _odd_integer("q", 1, "Exponent numerator: q/p (Table 1)", _PQ_RULE),
    positive("beta1", 25.0, "", "Law 1 gain beta1 (Table 1) [unit: rad^(1-q/p)/s]"),
    positive("beta2", 5.0, "", "Law 1 gain beta2 (Table 1) [unit: rad^(1-q/p) s^(q/p-1)]"),
    positive("K", 15.0, "", "Law 1 reaching gain K (Table 1) [unit: rad^(1-z)/s]"),
    positive("eta", 4.0, "rad/s2", "Law 1 integral switching gain eta (Table 1)"),
    positive("m1", 4.0, "1/s", "Law 2 gain m1 (Table 1)"),
    positive("m2", 0.8, "", "Law 2 gain m2 (Table 1) [unit: (rad/s)^(1-alpha)/s]"),
    Parameter("alpha", 0.1, "1", "Law 2 exponent alpha (Table 1)", minimum=0.0, maximum=1.0,
              min_open=True, max_open=True),
    positive("ell", 1.0, "s2", "Law 2 adaptation: theta_hat' = |s'|/ell (Table 1)"),
    positive("lambda", 2.0, "s",
             "Law 1 surface gain lambda (Table 1: 0.1, infeasible with g0 = 9.97 and the "
             "+10/-10.5 N m saturation; docs/controller.md)"),
    nonnegative("theta_hat0", 5.0, "",
                "Initial adaptive gain theta_hat(0) (Table 1: 5) [unit: rad/s for law 1, rad/s2 for "
                "law 2]"),
    Parameter("z", 0.1, "1", "Law 1 reaching exponent z (Table 1)", minimum=0.0, maximum=1.0,
              min_open=True),
    positive("zeta", 1.0, "1/s2", "Law 1 adaptation: theta_hat' = zeta |s| (default 1/ell)"),
    # law 2 additions
    nonnegative("b", 0.0, "1/s",
                "Law 2: extra damping b of s' (s'' + b s' = eq. 33); the paper's b cancels, "
                "0 gives eq. 33 exactly"),
    positive("cf_eps", 0.02, "rad", "Law 2: linear zone of fal(e1, q/p, cf_eps) regularising e1^(q/p)"),
    _finite("cf_u0", 0.0, "N.m", "Law 2: initial torque u(0) (u is a state)"),
    # law 3
    positive("st_c", 5.0, "",
             "Law 3: terminal surface s = e1 + |e2|^gamma sgn e2 / c, gamma = st_p/st_q "
             "[unit: rad^(gamma-1)/s^gamma]"),
    _odd_integer("st_p", 5, "Law 3 exponent numerator (gamma = st_p/st_q)", _ST_PQ_RULE),
    _odd_integer("st_q", 3, "Law 3 exponent denominator", _ST_PQ_RULE),
    positive("st_a0", 10.0, "rad^0.5/s2", "Law 3: initial super-twisting gain a(0)"),
    positive("st_a_min", 1.0, "rad^0.5/s2", "Law 3: floor of the adaptive gain a"),
    nonnegative("st_omega", 20.0, "rad^0.5/s3", "Law 3: adaptation rate of a"),
    positive("st_mu", 2e-4, "rad", "Law 3: boundary |s| = mu of the gain adaptation"),
    positive("st_eps", 0.25, "rad^0.5/s", "Law 3: b = 2 eps a (Shtessel et al.)"),
    # law 4
    positive("adrc_wc", 5.0, "rad/s",
             "Law 4: controller bandwidth wc (double pole at -wc); 5 rad/s stays below the "
             "first flexible mode (10 rad/s): at 20 rad/s Example 1 tracks 2x worse and the "
             "tip swings 6x more, and Example 2's 2 N.m actuator winds up and diverges"),
    # law 5
    nonnegative("pid_kp", 30.0, "N.m/rad", "Law 5: proportional gain"),
    nonnegative("pid_ki", 100.0, "N.m/(rad.s)", "Law 5: integral gain"),
    nonnegative("pid_kd", 3.0, "N.m.s/rad", "Law 5: derivative gain"),
    positive("pid_u_limit", 10.0, "N.m", "Law 5: conditional integration stops while |u| >= pid_u_limit"),
    # safeguards of laws 1 and 2, off by default (docs/robustness.md#safeguards)
    Parameter("anti_windup", False, "",
              "Laws 1, 2: while the measured applied torque falls short of u, integrators do not "
              "advance the way that widens the shortfall and the adaptation is frozen",
              type="Boolean", rule="anti_windup must be 0 or 1 (false or true)"),
    nonnegative("theta_hat_max", 0.0, "",
                "Laws 1, 2: projection theta_hat <= theta_hat_max (0: off) [unit: as theta_hat0]"),
    nonnegative("sigma", 0.0, "1/s",
                "Laws 1, 2: leakage theta_hat' = ... - sigma (theta_hat - theta_hat0) (0: off)"),
    nonnegative("l1_relay_eps", 0.0, "",
                "Law 1: boundary layer of the near-relay terms: |e|^(q/p) linear (fal) within "
                "l1_relay_eps (0: off, eq. 17) [unit: rad for e1, rad/s for e2]"),
    nonnegative("l1_sign_layer", 0.0, "rad",
                "Law 1: boundary layer of sgn s: sat(s / l1_sign_layer) (0: off, eq. 17)"),
    Parameter("restart_innovation", 0.0, "rad",
              "All laws: when the observer's innovation |y - x1_hat| exceeds this, the observer "
              "and the law start again from that y, as at the first step (a host that fed the "
              "first inputs as zeros; 0: off)", minimum=0.0, maximum=1e3),
    Parameter("predict_held_inputs", False, "",
              "Laws 1-5: outputs read while the inputs are still those of the last doStep (a "
              "Jacobi host reads before it sets the new ones) are computed at the new time, "
              "from the observer's prediction and the reference extrapolated across the step",
              type="Boolean", rule="predict_held_inputs must be 0 or 1 (false or true)"),
    Parameter("x1_hat0_error", 0.0, "rad",
              "Initial observer error: the observer starts at x1_hat = y - x1_hat0_error "
              "(0: from the measured y; an axis of the robustness maps)",
              minimum=-1e3, maximum=1e3),
    Parameter("transient_time", 0.0, "s",
              "All laws: duration D of a prescribed transient from the start: the law "
              "tracks r + p(t), p a quintic from the initial errors (y - r, x2_hat - r') "
              "to 0 at t0 + D (0: off, the initial error is the law's to remove)",
              minimum=0.0, maximum=1e3),
    # how the controller is read across a macro step (docs/cosimulation.md#controller-reading)
    enumeration("reading", SAMPLED_READING, "How the controller is read across a macro step",
                READINGS),
)

#: Conditions on several parameters.
RULES: tuple[CrossRule, ...] = (
    CrossRule(("q", "p"), "q < p", _PQ_RULE),
    CrossRule(("st_p", "st_q"), "1.0 < st_p / st_q < 2.0", _ST_PQ_RULE),
    CrossRule(("reading", "law", "anti_windup", "predict_held_inputs", "transient_time"),
              "reading == SAMPLED_READING or (law in CONTINUOUS_LAWS and not (anti_windup or "
              "predict_held_inputs or transient_time > 0.0))", _READING_RULE,
              {"SAMPLED_READING": SAMPLED_READING,
               "CONTINUOUS_LAWS": neso_control_laws.CONTINUOUS_LAWS}),
)

#: name -> parameter, and name -> default.
PARAMETERS_BY_NAME: dict[str, Parameter] = {p.name: p for p in PARAMETERS}
DEFAULTS: dict[str, float] = declared.defaults(PARAMETERS)

#: The observer's part of get_state(); the selected law's STATE_KEYS follow.
OBSERVER_STATE_KEYS: tuple[str, ...] = ("x1_hat", "x2_hat", "Omega_hat", "obs_h_last")

#: The measured-torque safeguards' part: the pairing (torque_pairing) and the observer's
#: last step, kept to redo it once its torque is known (docs/robustness.md#pairing-the-measured-torque).
BACKUP_STATE_KEYS: tuple[str, ...] = (
    "back_valid", "back_x1", "back_x2", "back_x3", "back_h_last", "back_y", "back_h")
SAFEGUARD_STATE_KEYS: tuple[str, ...] = (
    torque_pairing.STATE_KEYS + BACKUP_STATE_KEYS + transient_profile.STATE_KEYS)


def validate_parameters(values: dict) -> list[str]:
    """One message per bad parameter, naming it, its value and what is allowed."""
    return declared.validate(PARAMETERS, values, RULES, "NesoAtsmcController")


class NesoAtsmcModel:
    """Observer + the selected law, as a sampled-data controller.

    ``values``: parameters by name (missing ones take the defaults); ValueError lists every
    problem. ``initialize`` sets the state; then at each communication point ``output`` (pure)
    and ``advance`` (across the step). Outputs: (u, e, s, x1_hat, x2_hat, Omega_hat, theta_hat).
    The measured-torque safeguards pair each received tau_applied with the command it answers
    (torque_pairing) and, when it arrives a step late, redo the observer's last step with it.
    """

    def __init__(self, values: dict) -> None:
        checked = declared.checked_values(PARAMETERS, values, RULES, "NesoAtsmcController")
        p = {name: float(v) for name, v in checked.items()}
        self.parameters: dict[str, float] = p
        self.use_measured_torque = int(p["use_measured_torque"]) == 1
        self.anti_windup = int(p["anti_windup"]) == 1
        self.predict_held = int(p["predict_held_inputs"]) == 1
        self.pairing_on = self.use_measured_torque or self.anti_windup or self.predict_held
        self.restart_innovation = p["restart_innovation"]
        self.continuous = int(p["reading"]) == CONTINUOUS_READING
        self.observer = neso_observer.NesoObserver(
            p["g0"], p["delta"], int(p["observer"]),
            (p["fal_a1"], p["fal_a2"], p["fal_a3"]), p["fal_eps"], p["gz_amplitude"],
            neso_observer.HOLD if self.continuous else int(p["obs_discretization"]),
        )
        self.law = neso_control_laws.LAWS_BY_NUMBER[int(p["law"])].law_class(p)
        self.pairing = torque_pairing.TorquePairing()
        self.profile = transient_profile.TransientProfile(p["transient_time"])
        self.state_keys = OBSERVER_STATE_KEYS + self.law.STATE_KEYS + SAFEGUARD_STATE_KEYS
        self._last_inputs: tuple | None = None  # (y, r, dr, ddr) of the law's last output
        self._last_u = 0.0
        self.initialize(0.0, 0.0)

    # -- state -------------------------------------------------------------------------------
    def initialize(self, t0: float, y0: float, restart: bool = False) -> None:
        """The state at t0: x1_hat = y0 - x1_hat0_error (a restart: y0), x2_hat = x2_hat0,
        Omega_hat = Omega_hat0, the law's initial state, no torque pairing yet. t0 is not
        needed: every law is time-invariant."""
        p = self.parameters
        self._last_inputs = None
        x1 = y0 if restart else y0 - p["x1_hat0_error"]
        self.observer.reset(x1, p["x2_hat0"], p["Omega_hat0"], 0.0)
        self.law.reset(p)
        self.pairing.reset()
        self.profile.reset()
        self._backup = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def get_state(self) -> dict[str, float]:
        """The whole internal state as a JSON-serialisable dict of floats (keys state_keys)."""
        obs = self.observer
        return {"x1_hat": obs.x1, "x2_hat": obs.x2, "Omega_hat": obs.x3,
                "obs_h_last": obs.h_last, **self.law.get_state(), **self.pairing.get_state(),
                **dict(zip(BACKUP_STATE_KEYS, self._backup)), **self.profile.get_state()}

    def set_state(self, state: dict[str, float]) -> None:
        """Restore a state of get_state(); stepping on then reproduces results bit for bit."""
        missing = [k for k in self.state_keys if k not in state]
        if missing:
            raise ValueError(f"controller state lacks {', '.join(missing)}")
        values = {k: float(state[k]) for k in self.state_keys}
        bad = [k for k, v in values.items() if not math.isfinite(v)]
        if bad:
            raise ValueError(f"controller state has non-finite {', '.join(bad)}")
        self._last_inputs = None
        self.observer.reset(values["x1_hat"], values["x2_hat"], values["Omega_hat"],
                            values["obs_h_last"])
        self.law.set_state(values)
        self.pairing.set_state(values)
        self.profile.set_state(values)
        self._backup = tuple(values[k] for k in BACKUP_STATE_KEYS)

    def restart_due(self, y: float) -> bool:
        """The innovation y - x1_hat exceeds restart_innovation (the safeguard is on)."""
        return self.restart_innovation > 0.0 and abs(y - self.observer.x1) > self.restart_innovation

    # -- the sampled-data interface ------------------------------------------------------------
    def output(
        self, t: float, y: float, r: float, dr: float, ddr: float, tau_measured: float
    ) -> tuple[float, float, float, float, float, float, float]:
        """(u, e, s, x1_hat, x2_hat, Omega_hat, theta_hat) at the communication point t.

        A function of the inputs and the state only: calling it again gives the same values
        (a due restart is computed on a copy of the state). tau_measured is used by
        ``advance`` only.
        """
        if self.predict_held and self.pairing.previous_inputs() == (y, r, dr, ddr):
            return self._predicted_output(t, (y, r, dr, ddr))
        if self.restart_due(y):
            saved = self.get_state()
            self.initialize(t, y, restart=True)
            values = self.output(t, y, r, dr, ddr, tau_measured)
            self.set_state(saved)
            return values
        x1, x2, x3 = self.observer.estimates(y)
        u, s, gain = self.law.output(y, *self._shaped(t, y, r, dr, ddr), x1, x2, x3)
        # advance() at the same inputs (a Gauss-Seidel master reads u, then steps) reuses this
        self._last_inputs = (y, r, dr, ddr)
        self._last_u = u
        return (u, y - r, s, x1, x2, x3, gain)

    def _shaped(self, t: float, y: float, r: float, dr: float,
                ddr: float) -> tuple[float, float, float]:
        """The reference the law tracks: (r, r', r'') plus the transient profile, which
        starts from the errors y - r and x2_hat - r' (transient_profile)."""
        return self.profile.shaped(t, y - r, self.observer.x2 - dr, r, dr, ddr)

    def _predicted_output(self, t: float, inputs: tuple[float, float, float, float]) -> tuple:
        """The outputs at the end of the last step, its inputs held: the observer's
        prediction there (not corrected with the old y) and r, r' carried across the step."""
        _, r, dr, ddr = inputs
        obs = self.observer
        h = obs.h_last
        x1, x2, x3 = obs.x1, obs.x2, obs.x3
        r_new = r + h * (dr + 0.5 * h * ddr)
        dr_new = dr + h * ddr
        u, s, gain = self.law.output(x1, *self._shaped(t, x1, r_new, dr_new, ddr), x1, x2, x3)
        self._last_inputs = None  # the law's terms are not those of these inputs
        return (u, x1 - r_new, s, x1, x2, x3, gain)

    def _stale_command(self, t: float, inputs: tuple[float, float, float, float]) -> float:
        """The u a host read at t with the last step's inputs still set (a Jacobi exchange)."""
        if self.predict_held:
            return self._predicted_output(t, inputs)[0]
        return self._command(t, inputs)

    def _command(self, t: float, inputs: tuple[float, float, float, float]) -> float:
        """The law's u at t, these inputs and the current state (its terms kept for advance)."""
        y, r, dr, ddr = inputs
        x1, x2, x3 = self.observer.estimates(y)
        return self.law.output(y, *self._shaped(t, y, r, dr, ddr), x1, x2, x3)[0]

    def advance(
        self, t: float, h: float, y: float, r: float, dr: float, ddr: float,
        tau_measured: float,
    ) -> None:
        """Advance observer and law across [t, t + h], inputs and the u of ``output`` held.

        The observer is fed that u or, with use_measured_torque = 1, the measured torque
        paired with its command (docs/robustness.md#pairing-the-measured-torque).
        """
        if h < 0.0:
            raise ValueError(f"controller step h = {h} must be >= 0")
        if h == 0.0:
            return
        if self.restart_due(y):
            self.initialize(t, y, restart=True)
        self.profile.start(t, y - r, self.observer.x2 - dr)
        if self.pairing_on and not self.continuous:
            self._advance_paired(t, h, (y, r, dr, ddr), tau_measured)
            return
        if self._last_inputs != (y, r, dr, ddr):
            self._last_u = self._command(t, (y, r, dr, ddr))
        self._last_inputs = None  # the state changes below
        if self.continuous:
            self.advance_continuous(h, y, r, dr, ddr, tau_measured)
            return
        self.law.advance(h, 0.0)
        self.observer.advance(h, y, self._last_u)

    def _advance_paired(self, t: float, h: float, inputs: tuple[float, float, float, float],
                        tau: float) -> None:
        """advance() with the safeguards that use the measured torque (module docstring)."""
        pairing, observer = self.pairing, self.observer
        self._last_inputs = None  # the state changes below
        previous = pairing.previous_inputs()
        stale = self._stale_command(t, previous) if previous is not None else 0.0
        command = self._command(t, inputs)
        if previous is None:
            stale = command
        gap = pairing.observe(tau, command, stale)
        u_obs = command
        if pairing.pair_delay == 0.0:
            u_obs = tau
        elif pairing.pair_delay == 1.0:
            u_obs = pairing.forward_guess(tau, command, stale)
            valid, x1, x2, x3, h_last, y_back, h_back = self._backup
            if valid != 0.0 and self.use_measured_torque:  # redo the last step with its torque
                observer.reset(x1, x2, x3, h_last)
                observer.advance(h_back, y_back, tau)
                self._command(t, inputs)  # the law's terms from the corrected estimates
        self.law.advance(h, gap if self.anti_windup else 0.0)
        pairing.remember(inputs, command, stale)
        self._backup = (1.0, observer.x1, observer.x2, observer.x3, observer.h_last,
                        inputs[0], h)
        observer.advance(h, inputs[0], u_obs if self.use_measured_torque else command)

    # -- the continuous reading ----------------------------------------------------------------
    def rates(self, x: list[float], y: float, r: float, dr: float, ddr: float,
              tau_measured: float) -> list[float]:
        """d/dt of (x1_hat, x2_hat, Omega_hat, the law's states) at the state x, inputs held:
        u is the law's output at x (the law's state is set to x's part first)."""
        law = self.law
        for key, value in zip(law.STATE_KEYS, x[3:]):
            setattr(law, key, value)
        u = law.output(y, r, dr, ddr, x[0], x[1], x[2])[0]
        d1, d2, d3 = self.observer.derivatives(
            x[0], x[1], x[2], y, tau_measured if self.use_measured_torque else u)
        return [d1, d2, d3, *law.rates(y, r, dr, ddr, u)]

    def advance_continuous(self, h: float, y: float, r: float, dr: float, ddr: float,
                           tau_measured: float) -> None:
        """The continuous reading across h: classical RK4 on observer and law together in
        ceil(h / max_substep) equal substeps (the observer's stability limit), y, r, dr, ddr
        held (docs/cosimulation.md#controller-reading)."""
        obs = self.observer
        n_sub = max(1, math.ceil(h / obs.max_substep - 1e-9))
        hs = h / n_sub
        half = 0.5 * hs
        sixth = hs / 6.0
        f = self.rates
        x = [obs.x1, obs.x2, obs.x3, *(getattr(self.law, k) for k in self.law.STATE_KEYS)]
        for _ in range(n_sub):
            a = f(x, y, r, dr, ddr, tau_measured)
            b = f([xi + half * ai for xi, ai in zip(x, a)], y, r, dr, ddr, tau_measured)
            c = f([xi + half * bi for xi, bi in zip(x, b)], y, r, dr, ddr, tau_measured)
            d = f([xi + hs * ci for xi, ci in zip(x, c)], y, r, dr, ddr, tau_measured)
            x = [xi + sixth * (ai + 2.0 * (bi + ci) + di)
                 for xi, ai, bi, ci, di in zip(x, a, b, c, d)]
        obs.reset(x[0], x[1], x[2], h)
        for key, value in zip(self.law.STATE_KEYS, x[3:]):
            setattr(self.law, key, value)
