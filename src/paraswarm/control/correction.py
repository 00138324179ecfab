"""Moving-horizon correction of the kinematic model (seed paper eq. 26).

From the last ``N_real + 1`` measured partial states ``(x, y, h, psi)`` at ``T_track``
spacing, estimate ``lambda = (lambda_h, lambda_d)`` so that the kinematic model (eq. 10)
with ``v_h + lambda_h`` and ``v_d + lambda_d``, started at the first measurement
(``x_0 = C x_real``, the paper's known initial state), reproduces the others:

    min_lambda  sum_{l=1}^{N_real} ||x_l - x_real,l||_Qcor^2 + ||lambda||_Rcor^2.

The heading input on each interval is the measured heading change over it, so the
model's heading matches the measurements exactly, and eq. 10's positions are then affine
in ``lambda``: eq. 26 is a regularised linear least-squares problem, solved exactly. Its regressors are computed from the kinematic model itself
(:meth:`KinematicModel.propagate`, exact for a constant heading rate), with unit changes
of the parameters; nothing is re-derived here.

What a flight's windows can tell (beyond the paper; ``bench/error_budget.py``):
:class:`SpeedFilter` is the linear-Gaussian model of the windows' estimates over a
flight: a window of ``N_real T_track`` seconds in turbulence sees the persistent model
error plus the gust averaged over the window (Dryden, correlated over ``L / V``, about
28 s above 600 m), the model error's prior from the vehicle's stated aerodynamic
dispersion; its posterior is what any estimator can learn from them.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from dataclasses import dataclass

import numpy as np
from ..models.kinematic import KinematicModel
from ..models.params import AERO_COEFFICIENTS, ParafoilParams
from ..models.trim import glide
from ..settings import CorrectionSettings
from ..wind.dryden import intensities, scale_lengths

__all__ = ["CorrectionSettings", "Correction", "correct_model", "SpeedFilter", "speed_prior_std",
           "window_gust_variance", "MISFIT_STD_MPS"]

#: A window's eq. 26 estimate's standard deviation in still air, m/s: the kinematic
#: model's own misfit (:class:`SpeedFilter`).
MISFIT_STD_MPS = 0.05


@dataclass
class Correction:
    """Result of eq. 26: the corrections and the corrected model."""

    lambda_h: float
    lambda_d: float
    model: KinematicModel
    residual_rms_m: float
    solve_time_s: float


def _positions(model: KinematicModel, z: np.ndarray, rates: np.ndarray, dt: float) -> np.ndarray:
    x = z[0].copy()
    out = []
    for u in rates:
        x = model.propagate(x, u, dt)
        out.append(x[:3])
    return np.array(out)


def correct_model(model: KinematicModel, measurements, dt: float,
                  settings: CorrectionSettings | None = None, speed_offsets=None) -> Correction:
    """Solve eq. 26 on ``measurements`` ((N_real + 1, 4): x, y, h, psi at ``dt`` spacing).

    The corrections are with respect to the uncorrected speeds of ``model`` (its own
    ``lambda`` are replaced, not accumulated).
    """
    s = settings or CorrectionSettings()
    t0 = time.perf_counter()
    z = np.asarray(measurements, dtype=float)
    if z.ndim != 2 or z.shape[1] != 4 or len(z) < 2:
        raise ValueError(f"correct_model: measurements must be (N+1, 4) with N >= 1, got shape {z.shape}")
    rates = np.diff(np.unwrap(z[:, 3])) / dt
    base = dataclasses.replace(model, lambda_h=0.0, lambda_d=0.0)
    p0 = _positions(base, z, rates, dt)
    cols = [_positions(dataclasses.replace(base, lambda_h=1.0), z, rates, dt) - p0,
            _positions(dataclasses.replace(base, lambda_d=1.0), z, rates, dt) - p0]
    reg = [s.r_lambda, s.r_lambda]
    if speed_offsets is not None:  # after the columns (differences from the unshifted p0)
        # Known per-interval changes of the nominal speeds (e.g. the glide at the applied
        # symmetric brake): the positions are linear in (v_h, v_d), so they enter p0 as
        # the displacement they cause, and lambda stays the model error at trim.
        dv = np.asarray(speed_offsets, dtype=float).reshape(len(rates), 2)
        steps = np.diff(np.vstack([np.zeros(3), cols[0]]), axis=0)  # per-interval displacement per m/s of v_h
        disp = np.column_stack([steps[:, 0] * dv[:, 0], steps[:, 1] * dv[:, 0], -dt * dv[:, 1]])
        p0 = p0 + np.cumsum(disp, axis=0)
    w = np.sqrt(np.array([s.q_pos, s.q_pos, s.q_alt]))
    A = np.column_stack([(c * w).ravel() for c in cols])
    b = ((z[1:, :3] - p0) * w).ravel()
    n = len(rates)
    A_reg = np.vstack([A, np.diag(np.sqrt(n * np.array(reg)))])
    b_reg = np.concatenate([b, np.zeros(len(reg))])
    theta, *_ = np.linalg.lstsq(A_reg, b_reg, rcond=None)
    if not math.isinf(s.lambda_bound):
        # lambda_h enters only the x, y rows and lambda_d only the h rows: two separate
        # one-dimensional problems, whose bounded solutions are the clipped ones (exact).
        theta = np.clip(theta, -s.lambda_bound, s.lambda_bound)
    lam_h, lam_d = float(theta[0]), float(theta[1])
    corrected = dataclasses.replace(model, lambda_h=lam_h, lambda_d=lam_d)
    resid = A @ theta - b
    return Correction(lambda_h=lam_h, lambda_d=lam_d, model=corrected,
                      residual_rms_m=float(np.sqrt(np.mean(resid ** 2))), solve_time_s=time.perf_counter() - t0)


@functools.lru_cache(maxsize=16)
def speed_prior_std(three_sigma_fraction: float, delta_s: float) -> tuple[float, float]:
    """Standard deviations of the straight-glide speeds over dispersed vehicles.

    The first-order propagation ``sum_i (dv/dc_i c_i)^2 (f/3)^2`` through one trim per
    aerodynamic coefficient (relative steps of 1e-3), for vehicles dispersed as
    :meth:`~paraswarm.models.params.ParafoilParams.dispersed` draws them: the prior of
    :class:`SpeedFilter`. For the paper's 5 % at ``delta_s`` = 0.25: 0.09 and 0.23 m/s.

    Parameters
    ----------
    three_sigma_fraction : float
        Three standard deviations of every coefficient as a fraction of its value.
    delta_s : float
        Symmetric brake of the glide.

    Returns
    -------
    (float, float)
        Standard deviations of ``v_h`` and ``v_d``, m/s.
    """
    if not 0.0 <= three_sigma_fraction < 1.0:
        raise ValueError(f"speed_prior_std: three_sigma_fraction must lie in [0, 1), got {three_sigma_fraction}")
    p = ParafoilParams()
    g0 = glide(p, delta_s)
    var = np.zeros(2)
    eps = 1e-3
    for name in AERO_COEFFICIENTS:
        c = getattr(p, name)
        if c == 0.0:
            continue
        g = glide(dataclasses.replace(p, **{name: c * (1.0 + eps)}), delta_s)
        var += (np.array([g.horizontal_speed - g0.horizontal_speed, g.sink_rate - g0.sink_rate]) / eps) ** 2
    s = three_sigma_fraction / 3.0
    return float(math.sqrt(var[0]) * s), float(math.sqrt(var[1]) * s)


def window_gust_variance(sigma: float, tau: float, window_s: float) -> float:
    """Variance of the time average of a first-order Gauss-Markov gust.

    ``sigma^2 2 (x - 1 + e^-x) / x^2`` with ``x = window_s / tau``: ``sigma^2`` for a
    short window, ``2 sigma^2 tau / window_s`` for a long one. (The Dryden lateral and
    vertical gusts are second order; as first order their window variance is
    overestimated by 6 % at a 28 s correlation time and a 10 s window, 31 % at 5 s.)

    Parameters
    ----------
    sigma : float
        Standard deviation of the gust, m/s.
    tau : float
        Correlation time, s (<= 0: no gust).
    window_s : float
        Length of the average, s (>= 0).

    Returns
    -------
    float
        The variance, (m/s)^2.
    """
    if window_s < 0:
        raise ValueError(f"window_gust_variance: window_s must be >= 0 (s), got {window_s}")
    if tau <= 0 or sigma == 0:
        return 0.0
    x = window_s / tau
    if x < 1e-6:
        return sigma ** 2
    return sigma ** 2 * 2.0 * (x + math.expm1(-x)) / x ** 2


class SpeedFilter:
    """The windows' eq. 26 estimates over a flight as a linear-Gaussian model: what they
    can tell about the model error (beyond the paper; ``bench/error_budget.py``).

    Per speed (``lambda_h`` along the heading, ``lambda_d`` the sink), a Kalman filter on
    ``(lambda, g)``: ``lambda`` the constant model error, prior ``N(0, prior_std^2)``;
    ``g`` the gust averaged over a window, a first-order Gauss-Markov process with the
    Dryden intensity and scale length at the vehicle's altitude (``sigma_u``, ``L_u`` for
    the heading, ``sigma_w``, ``L_w`` for the sink; correlation time ``L / V``) and the
    stationary variance :func:`window_gust_variance`. A window measures ``lambda + g``
    with the still-air misfit ``misfit_std`` (its eq. 26 estimate is bounded by
    ``CorrectionSettings.lambda_bound`` and slightly shrunk by ``r_lambda``, which the
    model does not include: it then trusts the windows a little less than it could).
    In still air the filter is the running mean of the windows; in light turbulence
    above 600 m (``sigma`` 2.2 m/s over 28 s) a 10 s window's gust has a standard
    deviation of 2 m/s against a model error of 0.1-0.2 m/s, and the filter moves
    ``lambda`` by a few per cent of what the windows show.

    Parameters
    ----------
    prior_std : (float, float)
        Prior standard deviations of ``(lambda_h, lambda_d)``, m/s.
    turbulence : str
        Dryden level (``none``, ``light``, ``moderate``, ``severe``).
    airspeed : float
        Airspeed for the correlation times, m/s.
    window_s : float
        Length of a full window, s (:meth:`update` may be told a shorter one).
    misfit_std : float, optional
        Still-air standard deviation of a window's estimate, m/s (:data:`MISFIT_STD_MPS`).
    """

    def __init__(self, prior_std, turbulence: str, airspeed: float, window_s: float,
                 misfit_std: float = MISFIT_STD_MPS):
        for name, v in (("airspeed", airspeed), ("window_s", window_s), ("misfit_std", misfit_std)):
            if not v > 0:
                raise ValueError(f"SpeedFilter: {name} must be positive, got {v}")
        self.prior_std = tuple(float(v) for v in prior_std)
        if len(self.prior_std) != 2 or min(self.prior_std) < 0:
            raise ValueError(f"SpeedFilter: prior_std must be two standard deviations >= 0, got {prior_std}")
        self.turbulence = turbulence
        self.airspeed = float(airspeed)
        self.window_s = float(window_s)
        self.r = float(misfit_std) ** 2
        self.x = np.zeros((2, 2))  # per speed: (lambda, g)
        self.P: np.ndarray | None = None
        self.t: float | None = None

    @property
    def posterior_std(self) -> tuple[float, float]:
        """Standard deviations (m/s) of ``(lambda_h, lambda_d)`` given the windows taken
        so far (the prior's before the first): what the measurements have told about
        the model error. It depends on the windows' times, lengths and altitudes only, not
        on their values (a linear-Gaussian model), so it says in advance how much a flight
        can tell (``bench/error_budget.py``)."""
        if self.P is None:
            return (float(self.prior_std[0]), float(self.prior_std[1]))
        return (math.sqrt(max(float(self.P[0][0, 0]), 0.0)), math.sqrt(max(float(self.P[1][0, 0]), 0.0)))

    def gust(self, altitude_m: float, window_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Window-mean gust variances ((m/s)^2) and correlation times (s) of the two
        speeds at ``altitude_m`` (m, as the turbulence model takes it) over a window of
        ``window_s`` (default the full window)."""
        w = self.window_s if window_s is None else float(window_s)
        s_u, _, s_w = (float(v) for v in intensities(altitude_m, self.turbulence))
        L_u, _, L_w = (float(v) for v in scale_lengths(altitude_m, self.turbulence))
        tau = np.array([L_u, L_w]) / self.airspeed
        var = np.array([window_gust_variance(s, t, w) for s, t in zip((s_u, s_w), tau)])
        return var, tau

    def update(self, t: float, altitude_m: float, lam_h: float, lam_d: float,
               window_s: float | None = None) -> tuple[float, float]:
        """Take one window's eq. 26 estimates and return the filtered corrections.

        Parameters
        ----------
        t : float
            End time of the window, s.
        altitude_m : float
            Altitude at its end, m (as the turbulence model takes it).
        lam_h, lam_d : float
            The window's estimates, m/s.
        window_s : float, optional
            The window's length, s (default the full window).

        Returns
        -------
        (float, float)
            The filtered ``(lambda_h, lambda_d)``, m/s.
        """
        var, tau = self.gust(altitude_m, window_s)
        first = self.P is None
        if first:
            self.P = np.array([np.diag([p ** 2, v]) for p, v in zip(self.prior_std, var)])
        H = np.ones(2)
        for k, y in enumerate((lam_h, lam_d)):
            if not first:  # predict: lambda constant, the gust Gauss-Markov over t - t_last
                phi = math.exp(-(t - self.t) / tau[k]) if tau[k] > 0 else 0.0
                F = np.diag([1.0, phi])
                self.x[k] = F @ self.x[k]
                self.P[k] = F @ self.P[k] @ F.T + np.diag([0.0, var[k] * (1.0 - phi ** 2)])
            S = float(H @ self.P[k] @ H) + self.r
            K = self.P[k] @ H / S
            self.x[k] = self.x[k] + K * (y - float(H @ self.x[k]))
            self.P[k] = self.P[k] - np.outer(K, H @ self.P[k])
        self.t = float(t)
        return float(self.x[0, 0]), float(self.x[1, 0])
