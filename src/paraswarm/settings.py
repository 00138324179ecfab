"""The settings tree: every tuning quantity of paraswarm, typed, with units and docs.

One frozen dataclass per section, gathered in :class:`Settings`:

=============  =======================================================================
``landing``    the landing OCP (eq. 11) and its collision-avoidance form (eq. 24-25)
``replan``     sequential collision-free replanning (eq. 22-25)
``nmpc``       the tracking NMPC (eq. 27-31) and its wind observer
``correction`` the moving-horizon model correction (eq. 26) and how windows combine
``guidance``   the agent's guidance policy between re-plans
``phases``     the altitude schedule: every height threshold of the flight, in one place
``run``        the coordinated closed loop: replanning, proximity re-plans, execution
``assurance``  separation assurance in flight: intents, conflict prediction, resolution
``estimation`` the wind the guidance and NMPC fly in: the forecast, or estimated by height
``sim``        the truth simulator's integration
=============  =======================================================================

Set from three places, later wins: the defaults here, a ``[settings.SECTION]`` table
in the scenario file, and ``--set SECTION.FIELD=VALUE`` on the command line
(:func:`parse_assignment`). Values from outside are validated at that boundary
(:meth:`Settings.merged`): an unknown key or a wrong type raises :class:`SettingsError`
naming the source, the key and the closest valid key. Inside the package the sections
are plain frozen dataclasses.

Every field is declared with :func:`setting`: its one-line doc and unit are the field's
metadata, read by ``paraswarm settings`` (:meth:`Settings.to_toml`) and checked by the
test suite. Values that follow from the scenario (the safety distance, the control and
guidance periods, the planning trim) are not settings; the consumers derive them.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
import typing
from dataclasses import dataclass, field
from typing import Any, Mapping

from .fields import declare, document, field_doc

__all__ = [
    "ORDERS", "INITIAL_METHODS", "PROXIMITY_RULES", "WIND_ESTIMATES", "SECTIONS",
    "SettingsError", "setting", "field_doc",
    "LandingSettings", "ReplanSettings", "NMPCSettings", "CorrectionSettings", "GuidanceSettings",
    "PhaseSchedule", "RunSettings", "AssuranceSettings", "EstimationSettings", "SimSettings", "Settings", "parse_assignment",
]

#: Replanning orders (eq. 23): the paper's ascending control energy, and alternatives.
ORDERS = ("ascending", "descending", "id", "random")
#: Methods of the initial collision-free plan.
INITIAL_METHODS = ("sequential", "centralized", "centralized-aligned")
#: Rules of the proximity trigger (``run.proximity_rule``).
PROXIMITY_RULES = ("distance", "plan")
#: The wind the guidance and NMPC fly in (``estimation.wind``).
WIND_ESTIMATES = ("none", "own", "shared", "truth")


class SettingsError(ValueError):
    """A setting that cannot be used; the message is one line naming source and key."""


def setting(default: Any = dataclasses.MISSING, doc: str = "", unit: str = "", *, choices: tuple = (),
            factory: Any = dataclasses.MISSING, derived: str = "", unbounded: bool = False, **bounds) -> Any:
    """A settings field with its one-line ``doc``, ``unit`` and allowed ``choices``
    (:func:`paraswarm.fields.declare`; ``unit`` ``""``: unitless).

    ``derived``: the field is not part of the settings tree (not printed, not settable
    from files or ``--set``); the string names where its run-time value comes from.
    ``unbounded``: a number field that may be infinite (``inf``; JSON's ``null``, as a
    summary writes it); other number fields must be finite. ``bounds`` (``ge``, ``gt``,
    ``le``, ``lt``): the range ``__post_init__`` enforces, declared where the command
    line's short options read it.
    """
    return declare(default, doc, unit, choices=choices, factory=factory, derived=derived, unbounded=unbounded,
                   **bounds)


def _check(cond: bool, cls: str, name: str, what: str, value: Any) -> None:
    if not cond:
        raise ValueError(f"{cls}.{name} must {what}, got {value!r}")


def _nonneg(obj, *names: str) -> None:
    for name in names:
        v = getattr(obj, name)
        _check(v >= 0, type(obj).__name__, name, "be >= 0", v)  # NaN fails too


def _positive(obj, *names: str) -> None:
    for name in names:
        v = getattr(obj, name)
        _check(v > 0, type(obj).__name__, name, "be positive", v)


def _choice(obj, name: str, choices: tuple) -> None:
    v = getattr(obj, name)
    _check(v in choices, type(obj).__name__, name, f"be one of {', '.join(choices)}", v)


# ---------------------------------------------------------------------------- sections
@document
@dataclass(frozen=True)
class LandingSettings:
    """Discretisation and IPOPT settings of the landing problem (eq. 11) and of its
    collision-avoidance form (eq. 24-25)."""

    elements: int = setting(30, "finite elements of the Radau collocation; the heading rate is constant on each",
                            ge=2)
    degree: int = setting(3, "Radau collocation degree (1..9)", ge=1, le=9)
    beta: float = setting(10.0, "l1 penalty weight of the terminal conditions (eq. 11); must exceed their "
                                "multipliers", "1/m", gt=0.0)
    max_iter: int = setting(300, "IPOPT iteration limit of eq. 11")
    avoidance_max_iter: int = setting(100, "IPOPT iteration limit of eq. 25; a replan that fails keeps the "
                                           "current plan")
    max_cpu_time: float = setting(5.0, "IPOPT time limit of one solve", "s")
    tol: float = setting(1e-8, "IPOPT convergence tolerance of eq. 11")
    avoidance_tol: float = setting(1e-8, "IPOPT convergence tolerance of eq. 25")
    avoidance_window_s: float = setting(1.0, "half-width W of the trust region on the final time within which "
                                             "eq. 25 interpolates the frozen trajectories exactly", "s")
    avoidance_window_samples: int = setting(5, "samples M of each frozen trajectory per collocation node across "
                                               "the trust region")
    avoidance_mu_init: float = setting(0.1, "IPOPT's initial barrier parameter and bound push of a warm-started "
                                            "eq. 25 solve")
    avoidance_checks_per_element: int = setting(2, "points per element, uniform in time, where eq. 24 is enforced "
                                                   "on the collocation polynomial")
    avoidance_margin_m: float = setting(1.0, "added to the distance demanded at the check points (the curvature "
                                             "between them)", "m")
    avoidance_recovery_mps2: float = setting(0.5, "a pair closer than demanded is asked to open by at most "
                                                  "a t^2 / 2 after t seconds, with this a (beyond the paper)",
                                             "m/s^2")
    avoidance_form: str = setting("halfspace", "eq. 24 as written (ball) or its convex half-space linearisation "
                                               "about the current trajectory (halfspace; a failed solve retries "
                                               "the ball)", choices=("halfspace", "ball"))
    avoidance_restart: bool = setting(False, "where eq. 25 falls short of d_s, solve it again from plans without "
                                             "obstacles; for drops where d_s matters more than the landing point "
                                             "(beyond the paper)")
    avoidance_elastic_weight: float = setting(100.0, "cost of a metre of separation shortfall of the elastic "
                                                     "half-space rows (0: hard rows; beyond the paper)", "1/m")
    avoidance_buffer_weight: float = setting(5.0, "cost of a metre of shortfall within the planning buffer "
                                                  "(replan.buffer_m), per slack", "1/m")
    terminal_tolerance_m: float = setting(5.0, "a converged solve whose landing point or altitude misses by more "
                                               "is a failure and other heading branches are tried (beyond the "
                                               "paper)", "m")
    terminal_tolerance_deg: float = setting(5.0, "the same for the terminal heading", "deg")
    prune_branches: bool = setting(True, "do not retry a failed solve on a branch it cannot gain from: one not "
                                         "turnable before z_f, or after a re-plan short of range (beyond the paper)")
    reach_weight: float = setting(0.0, "cost per metre and node outside the point's reach disc less the margin (0: "
                                       "none; 0.03 for strong-wind days, mean wind ~6 m/s; beyond the paper)", "1/m")

    def __post_init__(self):
        n = "LandingSettings"
        _check(self.elements >= 2, n, "elements", "be at least 2", self.elements)
        _check(1 <= self.degree <= 9, n, "degree", "lie in 1..9", self.degree)
        _positive(self, "beta", "tol", "avoidance_tol", "avoidance_window_s", "avoidance_recovery_mps2",
                  "max_cpu_time", "terminal_tolerance_m", "terminal_tolerance_deg")
        _nonneg(self, "reach_weight")
        _check(self.max_iter >= 1, n, "max_iter", "be at least 1", self.max_iter)
        _check(self.avoidance_max_iter >= 1, n, "avoidance_max_iter", "be at least 1", self.avoidance_max_iter)
        _check(self.avoidance_checks_per_element >= 1, n, "avoidance_checks_per_element", "be at least 1",
               self.avoidance_checks_per_element)
        _check(self.avoidance_window_samples >= 2, n, "avoidance_window_samples", "be at least 2",
               self.avoidance_window_samples)
        _nonneg(self, "avoidance_margin_m", "avoidance_buffer_weight", "avoidance_elastic_weight",
                "avoidance_mu_init")
        _choice(self, "avoidance_form", ("ball", "halfspace"))


@document
@dataclass(frozen=True)
class ReplanSettings:
    """Sequential collision-free replanning (eq. 22-25)."""

    d_s: float = setting(50.0, "safety distance d_s", "m", derived="the scenario's landing.safety_distance")
    clock_dt: float = setting(0.1, "period of the dense absolute clock of the conflict checks (eq. 22)", "s")
    max_passes: int = setting(3, "bound on the replanning passes of one round", ge=1)
    order: str = setting("ascending", "replanning order (eq. 23; ascending control energy is the paper's)",
                         choices=ORDERS)
    seed: int = setting(0, "seed of the random order")
    relevance_radius_m: float = setting(100.0, "others farther than this from a parafoil's trajectory at all "
                                               "common times are not frozen into its eq. 25", "m")
    skip_resolved: bool = setting(True, "skip a parafoil whose conflicts the earlier replans of the pass removed")
    buffer_m: float = setting(20.0, "planning buffer: conflicts are detected and removed at d_s + buffer_m "
                                    "(beyond the paper)", "m")
    request_margin_m: float = setting(2.0, "distance demanded of each eq. 25 over d_s + buffer_m (eq. 25 holds "
                                           "at discrete check points)", "m")
    shortfall_tolerance_m: float = setting(1.0, "a replan still short of the demanded separation by more than "
                                                "this is adopted but not posed again in the round", "m")
    escalate: bool = setting(True, "when the sequential passes leave a pair within d_s at t0, solve each "
                                   "conflicting cluster jointly, then re-allocate its points (beyond the paper)")
    joint_max_size: int = setting(6, "largest cluster solved jointly (eq. 8 restricted to it); larger ones go "
                                     "to re-allocation")
    joint_max_time_s: float = setting(10.0, "IPOPT's time limit of one cluster's joint solve", "s")
    crossing_penalty: float = setting(1.0, "cost added per pair of crossing straight approaches when a "
                                           "cluster's points are re-allocated (in control-energy units)",
                                      "rad^2/s")
    stack_brake_step: float = setting(0.25, "vertical separation: members glide at the trim brake and this "
                                            "much below and above it (0: no vertical step)")
    reallocation_exhaustive: int = setting(7, "clusters up to this size try every assignment of their points; "
                                              "larger ones swap pairs until no swap helps")

    @property
    def d_plan(self) -> float:
        """The separation planned for, ``d_s + buffer_m``, m."""
        return self.d_s + self.buffer_m

    @property
    def d_request(self) -> float:
        """The separation demanded of each sub-problem, ``d_plan + request_margin_m``, m."""
        return self.d_plan + self.request_margin_m

    @property
    def soft_m(self) -> float:
        """The part of :attr:`d_request` beyond ``d_s`` (buffer and margin), m: the
        sub-problems' soft tier (:meth:`~paraswarm.planning.landing.LandingOCP.solve`)."""
        return self.d_request - self.d_s

    def __post_init__(self):
        n = "ReplanSettings"
        _positive(self, "d_s", "clock_dt")
        _check(self.max_passes >= 1, n, "max_passes", "be at least 1", self.max_passes)
        _choice(self, "order", ORDERS)
        _nonneg(self, "request_margin_m", "buffer_m", "shortfall_tolerance_m", "crossing_penalty",
                "stack_brake_step")
        _positive(self, "joint_max_time_s")
        _check(self.joint_max_size >= 2, n, "joint_max_size", "be at least 2", self.joint_max_size)
        _check(self.reallocation_exhaustive >= 1, n, "reallocation_exhaustive", "be at least 1",
               self.reallocation_exhaustive)
        if not self.relevance_radius_m > self.d_plan:
            raise ValueError(f"ReplanSettings.relevance_radius_m ({self.relevance_radius_m} m) must exceed "
                             f"d_s + buffer_m ({self.d_plan} m)")


@document
@dataclass(frozen=True)
class NMPCSettings:
    """The tracking NMPC (eq. 27-31) on the nominal 6-DOF model. Its period, trim brake
    and separation radius follow from the scenario (``rates.control_hz``,
    ``vehicle.trim_brake``, ``landing.safety_distance + separation_margin_m``)."""

    horizon: int = setting(10, "N_track, intervals of the prediction horizon")
    substeps: int = setting(4, "RK4 steps per interval")
    q_along: float = setting(0.0, "weight of the horizontal position error along the reference heading", "1/m^2")
    q_cross: float = setting(1.0, "weight of the horizontal position error across the reference heading",
                             "1/m^2")
    q_alt: float = setting(0.0, "weight of the altitude error", "1/m^2")
    q_psi: float = setting(100.0, "weight of the heading error", "1/rad^2")
    terminal_factor: float = setting(5.0, "Q_f = terminal_factor * Q (eq. 27)")
    r_delta: float = setting(20.0, "weight of (delta_s, delta_a) - u_ref")
    max_iter: int = setting(2, "Gauss-Newton iterations per solve")
    max_time_s: float = setting(0.5, "wall-time limit of one solve; a late solve applies the shifted previous "
                                     "solution", "s")
    q_energy: float = setting(2.0, "weight of the glide-path error e_along + G e_h, G the trim ground glide "
                                   "ratio (beyond the paper)", "1/m^2")
    q_separation: float = setting(25.0, "weight of the intrusion into the separation sphere about each "
                                        "neighbour's extrapolated position (0: off; beyond the paper)", "1/m^2")
    separation_margin_m: float = setting(20.0, "the separation sphere's radius over d_s", "m")
    q_landing: float = setting(20.0, "weight of the horizontal miss of the predicted touchdown point (0: off; "
                                     "beyond the paper)", "1/m^2")
    landing_extension_s: float = setting(20.0, "the touchdown term extrapolates a horizon ending less than this "
                                               "(of nominal sink) above the ground along the trim glide (0: the "
                                               "horizon's own crossing only)", "s")
    wind_observer_s: float = setting(3.0, "time constant of the wind observer's filter (0: off, the NMPC "
                                          "predicts in the known wind; beyond the paper)", "s")

    def __post_init__(self):
        n = "NMPCSettings"
        _check(self.horizon >= 1, n, "horizon", "be at least 1", self.horizon)
        _check(self.substeps >= 1, n, "substeps", "be at least 1", self.substeps)
        _check(self.max_iter >= 1, n, "max_iter", "be at least 1", self.max_iter)
        _nonneg(self, "q_along", "q_cross", "q_alt", "q_psi", "r_delta", "terminal_factor", "q_energy",
                "q_separation", "q_landing", "landing_extension_s", "wind_observer_s", "separation_margin_m")
        _positive(self, "max_time_s")


@document
@dataclass(frozen=True)
class CorrectionSettings:
    """The moving-horizon correction of the kinematic model (eq. 26) and how the
    windows' estimates are combined (a fixed gain)."""

    enabled: bool = setting(True, "apply eq. 26 before each scheduled re-plan")
    horizon: int = setting(10, "N_real, intervals of a window (N_real + 1 measurements)")
    q_pos: float = setting(1.0, "Q_cor weight on the horizontal position", "1/m^2")
    q_alt: float = setting(1.0, "Q_cor weight on the altitude", "1/m^2")
    r_lambda: float = setting(0.01, "R_cor weight on each correction, per interval (eq. 26)", "(s/m)^2")
    lambda_bound: float = setting(0.5, "bound on |lambda_h| and |lambda_d| (inf: unbounded; beyond the paper)",
                                  "m/s", unbounded=True)
    start_s: float = setting(15.0, "measurements before this time (the release transient) are not used", "s")
    gain: float = setting(0.1, "the fraction by which each window's estimate moves the correction in use (1: "
                               "each window alone, the paper)")
    brake_aware: bool = setting(True, "compare the measurements with the nominal glide at the brake actually "
                                      "held on each interval (beyond the paper)")

    def __post_init__(self):
        n = "CorrectionSettings"
        _check(self.lambda_bound > 0, n, "lambda_bound", "be positive (inf: unbounded)", self.lambda_bound)
        _check(self.horizon >= 1, n, "horizon", "be at least 1", self.horizon)
        _nonneg(self, "q_pos", "q_alt", "r_lambda", "start_s")
        _check(0.0 < self.gain <= 1.0, n, "gain", "lie in (0, 1]", self.gain)


@document
@dataclass(frozen=True)
class GuidanceSettings:
    """The agent's guidance between re-plans (beyond the paper unless said). Its period
    is the scenario's ``rates.guidance_hz``; its phases are :class:`PhaseSchedule`'s."""

    terminal_period_s: float = setting(2.0, "re-plan period in the terminal phase (below phases.terminal_m)", "s")
    terminal_lookahead: bool = setting(True, "enter the terminal period as soon as the next regular re-plan "
                                             "would come below phases.terminal_m")
    terminal_turn_factor: float = setting(1.25, "the planner's psi_dot_max is scaled by this in the terminal "
                                                "phase")
    range_reserve: float = setting(0.05, "fraction by which re-plans shorten the planning model's horizontal "
                                         "speed, among others (tapers to 0 from phases.reserve_full_m to "
                                         "phases.terminal_m)")
    reach_margin_sigma: float = setting(2.0, "with landing.reach_weight: plans keep in hand this many times the "
                                             "integral of sigma_u from 200 m up over the sink rate")
    close_altitude: bool = setting(True, "spread a re-plan's terminal altitude miss over the NMPC's reference, "
                                         "so its glide-path term brakes or releases for it")
    altitude_sync: bool = setting(True, "sample the NMPC's reference where its altitude equals the vehicle's "
                                        "(the paper samples at t_n + l T)")

    def __post_init__(self):
        n = "GuidanceSettings"
        _positive(self, "terminal_period_s", "terminal_turn_factor")
        _nonneg(self, "reach_margin_sigma")
        _check(0.0 <= self.range_reserve < 1.0, n, "range_reserve", "lie in [0, 1)", self.range_reserve)


@document
@dataclass(frozen=True)
class PhaseSchedule:
    """The flight's altitude schedule: every height threshold, in m above the landing
    area, in one place (beyond the paper, whose guidance has one phase)."""

    terminal_m: float = setting(200.0, "the terminal phase starts: re-plans every guidance.terminal_period_s, "
                                       "the sharper turn", "m", unbounded=True)
    observer_ceiling_m: float = setting(200.0, "the NMPC predicts with the observed gust below this", "m", unbounded=True)
    planning_wind_ceiling_m: float = setting(200.0, "re-plans use the observer's expected wind below this (0: "
                                                    "the known wind throughout)", "m", unbounded=True)
    reserve_full_m: float = setting(400.0, "the range reserve is full above this and tapers to 0 at "
                                           "terminal_m", "m", unbounded=True)
    correction_floor_m: float = setting(400.0, "eq. 26 is frozen below this (the last correction is kept)", "m", unbounded=True)
    replan_floor_m: float = setting(150.0, "an agent below this no longer re-solves for separation; it stays "
                                           "a frozen obstacle for the others", "m", unbounded=True)

    def __post_init__(self):
        _nonneg(self, *(f.name for f in dataclasses.fields(self)))


@document
@dataclass(frozen=True)
class RunSettings:
    """The coordinated closed loop (Algorithms 1-2): replanning, proximity re-plans,
    comparisons and execution."""

    replanning: bool = setting(True, "false: detect conflicts and report them, never replan (the paper's "
                                     "Fig. 14)")
    method: str = setting("sequential", "the initial collision-free plan (the loop's rounds always replan "
                                        "sequentially)", choices=INITIAL_METHODS)
    compare_centralized: bool = setting(False, "also solve the centralized baseline (eq. 8) at t0 for Table 3, "
                                               "not flown")
    centralized_max_time_s: float = setting(120.0, "IPOPT's time limit of the centralized baseline", "s", gt=0.0)
    verify_pricing: bool = setting(False, "agents re-solve every landing point at t0 to check the pricing "
                                          "(a diagnostic, timed apart)")
    proximity_horizon_s: float = setting(10.0, "look-ahead of the measured relative motion that triggers "
                                               "off-schedule re-plans (0: off; beyond the paper)", "s")
    proximity_cooldown_s: float = setting(1.0, "least time between two proximity re-plans of one agent", "s")
    proximity_start_s: float = setting(0.0, "no proximity re-plans before this time", "s")
    proximity_distance_m: float = setting(0.0, "predicted distance that triggers a proximity re-plan (0: d_s + "
                                               "replan.buffer_m)", "m")
    proximity_rule: str = setting("plan", "plan: only pairs closer than their plans bring them; distance: every "
                                          "pair predicted within the trigger distance", choices=PROXIMITY_RULES)
    proximity_plan_margin_m: float = setting(10.0, "plan rule: how much closer than planned a pair must be "
                                                   "predicted", "m")
    proximity_floor_m: float = setting(5.0, "plan rule: a pair predicted, or planned, within d_s + this always "
                                            "re-plans", "m")
    neighbour_radius_m: float = setting(400.0, "each agent's NMPC is told the others within this distance (0: "
                                               "none, no reactive separation)", "m")
    silent_periods: float = setting(2.0, "an agent that sends no valid guidance reply for this many guidance "
                                         "periods is declared non-cooperative (beyond the paper)")
    departure_m: float = setting(150.0, "a vehicle measured this far from its plan is declared non-cooperative "
                                        "(0: never)", "m")
    steering_effectiveness_min: float = setting(0.5, "a vehicle whose yaw rate follows less than this share "
                                                     "of its commands' (run.steering_window_s) is "
                                                     "non-cooperative (0: never; beyond the paper)")
    steering_excitation_radps: float = setting(0.01, "a window is judged only where its commanded yaw rates' RMS "
                                                     "is at least this", "rad/s")
    steering_window_s: float = setting(20.0, "the window of that steering check", "s")
    jobs: int = setting(1, "1: agents in this process; K > 1: K worker processes; 0: one worker per agent",
                        ge=0)
    address: str = setting("", "a Ray cluster's address: the agents' workers (run.jobs of them, 0: one per "
                               "agent) are Ray actors there; empty: this machine's processes")
    turbulence_band_m: tuple[float, float] = setting((0.0, math.inf), "the truth's turbulence blows only at "
                                                                      "heights low <= h < high (a diagnostic)",
                                                     "m")

    def __post_init__(self):
        n = "RunSettings"
        _choice(self, "method", INITIAL_METHODS)
        _choice(self, "proximity_rule", PROXIMITY_RULES)
        _check(self.jobs >= 0, n, "jobs", "be >= 0 (0: one worker per agent)", self.jobs)
        _positive(self, "silent_periods")
        _nonneg(self, "departure_m", "steering_effectiveness_min")
        _positive(self, "steering_window_s", "steering_excitation_radps")
        _nonneg(self, "proximity_horizon_s", "proximity_cooldown_s", "proximity_start_s", "proximity_distance_m",
                "proximity_plan_margin_m", "proximity_floor_m", "neighbour_radius_m")
        _positive(self, "centralized_max_time_s")
        lo, hi = self.turbulence_band_m
        _check(0.0 <= lo < hi, n, "turbulence_band_m", "be (low, high) heights with 0 <= low < high",
               self.turbulence_band_m)


@document
@dataclass(frozen=True)
class AssuranceSettings:
    """Separation assurance in flight (beyond the paper; :mod:`paraswarm.coordination.assurance`):
    the agents' broadcast intents, conflict prediction at the control rate with a
    turbulence margin, and coordinated full-authority resolution enforced in the NMPC."""

    enabled: bool = setting(False, "predict and resolve losses of separation every control period (false: the "
                                  "replanning and the NMPC's soft separation term only)")
    lookahead_s: float = setting(25.0, "how far ahead conflicts are predicted and manoeuvres simulated", "s",
                                 gt=0.0)
    resolve_s: float = setting(10.0, "conflicts predicted to begin within this look-ahead get manoeuvres; later "
                                     "ones are left to the re-planning", "s", gt=0.0)
    margin_sigma: float = setting(0.5, "the prediction margin in standard deviations of the pair's relative "
                                       "turbulent drift along their line of sight", "", ge=0.0)
    margin_max_m: float = setting(10.0, "cap of that drift margin", "m", ge=0.0)
    margin_horizon_s: float = setting(10.0, "the drift margin stops growing beyond this look-ahead (the "
                                            "tracking NMPC corrects slower drift)", "s", gt=0.0)
    buffer_m: float = setting(5.0, "a pair is in conflict when predicted within d_s + buffer_m + the drift "
                                   "margin", "m", ge=0.0)
    clear_m: float = setting(5.0, "a combination is chosen when predicted this far clear of the conflict "
                                  "distance; an advisory ends when tracking is predicted d_s + buffer_m + this apart",
                             "m", ge=0.0)
    stale_growth_mps: float = setting(1.0, "growth rate of the uncertainty of a vehicle known only by its "
                                           "beacon (no fresh intent: lost link, silent or declared)", "m/s",
                                      ge=0.0)
    r_manoeuvre: float = setting(1.0, "NMPC weight of the controls' departure from the manoeuvre's under an "
                                      "advisory", "", gt=0.0)
    q_slack: float = setting(100.0, "NMPC weight of the squared slack of the distance constraints under an "
                                    "advisory", "1/m^2", gt=0.0)
    slack_linear: float = setting(100.0, "NMPC weight of the slack itself (an exact penalty)", "1/m", ge=0.0)

    def __post_init__(self):
        _positive(self, "lookahead_s", "resolve_s", "margin_horizon_s", "r_manoeuvre", "q_slack")
        _nonneg(self, "margin_sigma", "margin_max_m", "buffer_m", "clear_m", "stale_growth_mps", "slack_linear")


@document
@dataclass(frozen=True)
class EstimationSettings:
    """The mean wind by height the guidance and NMPC fly in (beyond the paper;
    :mod:`paraswarm.wind.estimation`)."""

    wind: str = setting("none", "none: the forecast; own: each agent's estimate; shared: the coordinator's fusion "
                                "of all; truth: the true mean profile (an oracle)", choices=WIND_ESTIMATES)
    ground_station: bool = setting(False, "an anemometer at the landing area, 10 m up, reports every second "
                                          "(shared)")
    dropsonde: bool = setting(False, "a dropsonde over the landing area before the drop reports the wind every "
                                     "bin_m from above the highest release to the ground (shared)")
    prior_std_mps: float = setting(1.5, "the estimate's prior: the forecast error's standard deviation per "
                                        "component", "m/s")
    layer_m: float = setting(300.0, "the prior's correlation height of the forecast error", "m")
    bin_m: float = setting(25.0, "height bin the samples are pooled in", "m")
    model_std_mps: float = setting(0.5, "a sample's noise beside the turbulence (the nominal model's error)",
                                   "m/s")
    state_filter: bool = setting(True, "with [navigation] errors, the agents fly on a filtered state (false: "
                                       "on the measurements)")
    position_process_m: float = setting(0.2, "the state filter's position prediction error per control period "
                                             "beside the velocity's", "m")
    attitude_process_deg: float = setting(0.5, "the state filter's attitude prediction error per control "
                                               "period", "deg")

    def __post_init__(self):
        _choice(self, "wind", WIND_ESTIMATES)
        _positive(self, "prior_std_mps", "layer_m", "bin_m", "model_std_mps")
        _nonneg(self, "position_process_m", "attitude_process_deg")


@document
@dataclass(frozen=True)
class SimSettings:
    """The truth simulator's integration."""

    dt: float = setting(0.05, "Runge-Kutta step", "s")
    wind_dt: float = setting(0.1, "wind sample-and-hold period, and the log's; at most the control period", "s")
    max_time: float = setting(3600.0, "a vehicle still airborne then stops the run with an error", "s")

    def __post_init__(self):
        for name in ("dt", "wind_dt", "max_time"):
            v = getattr(self, name)
            _check(math.isfinite(v) and v > 0, "SimSettings", name, "be a positive number of seconds", v)
        _check(self.dt <= self.wind_dt + 1e-12, "SimSettings", "dt", f"not exceed wind_dt ({self.wind_dt} s)",
               self.dt)


#: The sections of the tree, in order: name -> class.
SECTIONS: dict[str, type] = {
    "landing": LandingSettings, "replan": ReplanSettings, "nmpc": NMPCSettings, "correction": CorrectionSettings,
    "guidance": GuidanceSettings, "phases": PhaseSchedule, "run": RunSettings, "assurance": AssuranceSettings,
    "estimation": EstimationSettings,
    "sim": SimSettings,
}


def _tree_fields(cls: type) -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(cls) if not f.metadata.get("derived")]


@dataclass(frozen=True)
class Settings:
    """The whole settings tree: one section per responsibility (:data:`SECTIONS`)."""

    landing: LandingSettings = field(default_factory=LandingSettings)
    replan: ReplanSettings = field(default_factory=ReplanSettings)
    nmpc: NMPCSettings = field(default_factory=NMPCSettings)
    correction: CorrectionSettings = field(default_factory=CorrectionSettings)
    guidance: GuidanceSettings = field(default_factory=GuidanceSettings)
    phases: PhaseSchedule = field(default_factory=PhaseSchedule)
    run: RunSettings = field(default_factory=RunSettings)
    assurance: AssuranceSettings = field(default_factory=AssuranceSettings)
    estimation: EstimationSettings = field(default_factory=EstimationSettings)
    sim: SimSettings = field(default_factory=SimSettings)

    # ------------------------------------------------------------------ plain data
    def to_dict(self) -> dict[str, dict[str, Any]]:
        """``{section: {field: value}}`` of every tree field (tuples as lists)."""
        out = {}
        for name in SECTIONS:
            sec = getattr(self, name)
            out[name] = {f.name: _plain(getattr(sec, f.name)) for f in _tree_fields(type(sec))}
        return out

    def replace(self, **values: Mapping[str, Any]) -> "Settings":
        """A copy with fields replaced, by section: ``replace(run={"replanning": False})``."""
        sections = {}
        for name, changes in values.items():
            if name not in SECTIONS:
                raise TypeError(f"Settings has no section {name!r}")
            sections[name] = dataclasses.replace(getattr(self, name), **changes)
        return dataclasses.replace(self, **sections)

    def merged(self, values: Mapping[str, Any], source: str) -> "Settings":
        """Validate ``values`` from outside and apply them over this tree.

        Parameters
        ----------
        values : mapping
            ``{section: {field: value}}`` (a scenario's ``[settings]`` table, a
            summary's ``settings``) or ``{"section.field": value}`` (``--set``); both
            forms may mix.
        source : str
            Where the values come from, for the messages (a file name, ``--set``).

        Raises
        ------
        SettingsError
            One line naming ``source``, the key and what is expected: an unknown section
            or field (with the closest valid key), a wrong type, a value outside its
            choices or range.
        """
        if not isinstance(values, Mapping):
            raise SettingsError(f"{source}: settings: expected a table of sections, got {type(values).__name__}")
        flat: dict[str, Any] = {}
        for key, value in values.items():
            if "." in key:
                flat[key] = value
            elif isinstance(value, Mapping):
                for k, v in value.items():
                    flat[f"{key}.{k}"] = v
            else:
                _unknown_key(key, source)
        changes: dict[str, dict[str, Any]] = {}
        for key, value in flat.items():
            section, _, name = key.partition(".")
            cls = SECTIONS.get(section)
            fields = {f.name: f for f in _tree_fields(cls)} if cls is not None else {}
            if cls is None or name not in fields:
                _unknown_key(key, source)
            changes.setdefault(section, {})[name] = _coerce(cls, fields[name], value, f"{source}: setting '{key}'")
        out = self
        for section, ch in changes.items():
            try:
                out = dataclasses.replace(out, **{section: dataclasses.replace(getattr(out, section), **ch)})
            except ValueError as exc:
                msg = str(exc)
                for name in ch:  # name the dotted key the class's message is about
                    msg = msg.replace(f"{SECTIONS[section].__name__}.{name}", f"{section}.{name}")
                raise SettingsError(f"{source}: setting: {msg}") from None
        return out

    def with_assignments(self, assignments, source: str = "--set") -> "Settings":
        """This tree with ``"SECTION.FIELD=VALUE"`` strings applied in order, later winning
        (:func:`parse_assignment`, then :meth:`merged`).

        Raises
        ------
        SettingsError
            A malformed assignment, an unknown key or a bad value.
        """
        out = self
        for text in assignments:
            out = out.merged(dict([parse_assignment(text)]), source)
        return out

    @classmethod
    def from_dict(cls, values: Mapping[str, Any], source: str = "<settings>") -> "Settings":
        """The defaults with ``values`` applied (:meth:`merged`)."""
        return cls().merged(values, source)

    def to_toml(self, docs: bool = True) -> str:
        """The tree as TOML, a ``[SECTION]`` table each, every field with its one-line
        doc and unit as a comment (``paraswarm settings``)."""
        lines = []
        for name, scls in SECTIONS.items():
            sec = getattr(self, name)
            if docs:
                lines.append("# " + " ".join((scls.__doc__ or "").split("Attributes")[0].split()))
            lines.append(f"[{name}]")
            for f in _tree_fields(scls):
                text = f"{f.name} = {_toml_value(getattr(sec, f.name))}"
                if docs:
                    choices = f.metadata.get("choices")
                    extra = f" ({' | '.join(map(str, choices))})" if choices else ""
                    text = f"{text:<40} # {field_doc(scls, f.name)}{extra}"
                lines.append(text)
            lines.append("")
        return "\n".join(lines)


def _plain(v: Any) -> Any:
    return list(v) if isinstance(v, tuple) else v


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(_toml_value(e) for e in v) + "]"
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    return str(v)


def _all_keys() -> list[str]:
    return [f"{s}.{f.name}" for s, c in SECTIONS.items() for f in _tree_fields(c)]


def _unknown_key(key: str, source: str) -> None:
    keys = _all_keys()
    close = difflib.get_close_matches(key, keys, n=1, cutoff=0.5)
    if not close and "." not in key:
        close = difflib.get_close_matches(key, list(SECTIONS), n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else \
        f"; sections: {', '.join(SECTIONS)} (paraswarm settings lists every key)"
    raise SettingsError(f"{source}: unknown setting '{key}'{hint}")


def _coerce(cls: type, f: dataclasses.Field, value: Any, where: str) -> Any:
    """``value`` as the field's type, or :class:`SettingsError`."""
    tp = typing.get_type_hints(cls)[f.name]
    unit = f.metadata.get("unit", "")
    u = f" in {unit}" if unit else ""
    choices = f.metadata.get("choices") or ()
    if tp is bool:
        if not isinstance(value, bool):
            raise SettingsError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise SettingsError(f"{where}: expected an integer{u}, got {value!r}")
        if choices and value not in choices:
            raise SettingsError(f"{where}: expected one of {', '.join(map(str, choices))}, got {value!r}")
        return value
    if tp is float:
        unbounded = f.metadata.get("unbounded", False)
        if value is None and unbounded:  # JSON has no infinity: a summary writes it as null
            return math.inf
        if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
            raise SettingsError(f"{where}: expected a number{u}, got {value!r}")
        if math.isinf(value) and not unbounded:
            raise SettingsError(f"{where}: expected a finite number{u}, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise SettingsError(f"{where}: expected a string, got {value!r}")
        if choices and value not in choices:
            close = difflib.get_close_matches(value, list(choices), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise SettingsError(f"{where}: expected one of {', '.join(choices)}, got {value!r}{hint}")
        return value
    if typing.get_origin(tp) is tuple:
        n = len(typing.get_args(tp))
        if isinstance(value, (list, tuple)):
            value = [math.inf if e is None else e for e in value]  # JSON's null for an infinity
        if not isinstance(value, list) or len(value) != n or any(
                isinstance(e, bool) or not isinstance(e, (int, float)) or math.isnan(e) for e in value):
            raise SettingsError(f"{where}: expected a list of {n} numbers{u}, got {value!r}")
        return tuple(float(e) for e in value)
    raise AssertionError(f"settings field {cls.__name__}.{f.name} has an unsupported type {tp}")


def parse_assignment(text: str) -> tuple[str, Any]:
    """``"SECTION.FIELD=VALUE"`` -> ``("SECTION.FIELD", value)``; the value is read as a
    TOML value (``true``, ``3``, ``0.5``, ``inf``, ``[0, 150]``, ``"row"``), a bare word
    as a string.

    Raises
    ------
    SettingsError
        No ``=`` or no ``SECTION.FIELD`` before it.
    """
    key, eq, raw = text.partition("=")
    key = key.strip()
    if not eq or "." not in key:
        raise SettingsError(f"--set {text!r}: expected SECTION.FIELD=VALUE, e.g. --set nmpc.q_landing=40")
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value
