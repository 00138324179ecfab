"""How far turbulence moves two vehicles apart: the relative drift's standard deviation.

Beyond the paper: the margin of the separation assurance's conflict prediction
(:mod:`paraswarm.coordination.assurance`). A parafoil drifts with the air it flies in;
a gust component of intensity ``sigma`` and scale length ``L``, met at airspeed ``V``,
is taken as a first-order Gauss-Markov process of correlation time ``T = L / V`` (the
form of Dryden's longitudinal filter; MIL-F-8785C). The position it adds over ``tau``
seconds has the variance of the integrated process (closed form)::

    Var(tau) = 2 sigma^2 T^2 (tau / T - 1 + exp(-tau / T)),

``sigma^2 tau^2`` for ``tau << T`` and ``2 sigma^2 T tau`` (a random walk) for ``tau >> T``.
Along the unit line of sight ``n`` between two vehicles the horizontal components
(``sigma_u = sigma_v``, ``L_u = L_v``) and the vertical one (``sigma_w``, ``L_w``) add:
``Var_n = (n_x^2 + n_y^2) Var_u + n_z^2 Var_w``.

Two vehicles. In the per-vehicle world (each vehicle its own realisation, the paper's)
their drifts are independent and the relative variance is ``2 Var_n``. In the shared
field (:mod:`.shared`) two vehicles ``r`` apart meet correlated gusts: the relative
variance is ``2 (1 - rho(r)) Var_n`` with ``rho`` the field's transverse correlation
``(1 - r / (2 L)) exp(-r / L)`` (the smaller of its two closed forms, clipped to
``[0, 1]``; the longitudinal one is ``exp(-r / L)``), so close vehicles drift together.
The gusts' own time structure along two paths through a frozen field is not modelled:
the correlation is the static one at their distance.
"""

from __future__ import annotations

import numpy as np

from .dryden import intensities, scale_lengths

__all__ = ["integrated_variance", "relative_drift_std", "shared_correlation"]


def integrated_variance(tau, sigma, T):
    """Variance of the displacement a first-order Gauss-Markov velocity of intensity
    ``sigma`` (m/s) and correlation time ``T`` (s) adds over ``tau`` seconds, m^2."""
    tau, sigma, T = np.asarray(tau, float), np.asarray(sigma, float), np.maximum(np.asarray(T, float), 1e-9)
    x = tau / T
    return 2.0 * sigma ** 2 * T ** 2 * (x - 1.0 + np.exp(-x))


def shared_correlation(r, L):
    """The shared field's transverse velocity correlation at distance ``r`` (m) for scale
    length ``L`` (m), clipped to ``[0, 1]``."""
    r, L = np.asarray(r, float), np.maximum(np.asarray(L, float), 1e-9)
    return np.clip((1.0 - r / (2.0 * L)) * np.exp(-r / L), 0.0, 1.0)


def relative_drift_std(tau, line_of_sight, distance, height_m, airspeed, level, field: str = "per-vehicle"):
    """Standard deviation of two vehicles' relative turbulent drift along their line of
    sight after ``tau`` seconds, m.

    Parameters
    ----------
    tau : array
        Look-ahead times, s.
    line_of_sight : (..., 3) array
        The vector between the two vehicles (any length; normalised here).
    distance : array
        Their distance, m (the shared field's correlation).
    height_m : float
        Height above ground the intensities and scale lengths are taken at, m.
    airspeed : float
        The vehicles' airspeed, m/s.
    level : str
        The turbulence level (:class:`~.dryden.Intensity`).
    field : str
        ``per-vehicle`` or ``shared``.
    """
    h = max(float(height_m), 1.0)
    su, _, sw = (float(np.asarray(v)) for v in intensities(h, level))
    Lu, _, Lw = (float(np.asarray(v)) for v in scale_lengths(h, level))
    V = max(float(airspeed), 1.0)
    n = np.asarray(line_of_sight, float)
    n = n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-9)
    horizontal, vertical = n[..., 0] ** 2 + n[..., 1] ** 2, n[..., 2] ** 2
    var = horizontal * integrated_variance(tau, su, Lu / V) + vertical * integrated_variance(tau, sw, Lw / V)
    if field == "shared":
        var = var * (1.0 - shared_correlation(distance, Lu))
    return np.sqrt(2.0 * var)
