"""Dryden turbulence (MIL-F-8785C, restated in MIL-HDBK-1797): the seed's ``w_d``.

Scale lengths and intensities depend on altitude (low altitude below 1000 ft,
medium/high altitude above 2000 ft from the probability-of-exceedance table, linear
interpolation in between); see ``docs/model.md``.

Realisation. Each component is the output of the standard shaping filter driven by
continuous white noise of intensity ``pi`` (i.e. one-sided spectral density 1 per rad/s,
the normalisation under which ``integral_0^inf |H(j w)|^2 dw = sigma^2`` reproduces the
one-sided spectra below). The filters are propagated in *normalised coordinates* whose
stationary covariance is the identity for every scale length and airspeed:

* longitudinal, ``H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + (L_u/V) s)``: one state
  ``z``, ``z_{k+1} = e^{-t} z_k + sqrt(1 - e^{-2t}) xi``, ``t = V dt / L_u``, output
  ``sigma_u z``;
* lateral and vertical, ``H(s) = sigma sqrt(L / (pi V)) (1 + sqrt(3) (L/V) s) / (1 + (L/V) s)^2``:
  the critically damped pair ``x'' + 2a x' + a^2 x = n`` (``a = V/L``) scaled by its
  stationary deviations ``(sqrt(pi/(4a^3)), sqrt(pi/(4a)))``; in those coordinates the
  exact transition over ``dt`` is ``e^{-t} [[1 + t, t], [-t, 1 - t]]``, the exact
  process-noise covariance is ``I - Phi Phi^T``, and the output is
  ``sigma (z_1 / 2 + sqrt(3) z_2 / 2)``.

Both are exact discretisations (the transition is the matrix exponential, the noise
covariance equals Van Loan's integral), so the output variance is ``sigma^2`` for any
step size; the scale lengths and intensities are re-evaluated at every step from the
vehicle's current altitude and airspeed, which is how a descending vehicle samples
the frozen field.
"""

from __future__ import annotations

from enum import Enum

import numpy as np

__all__ = [
    "Intensity",
    "DrydenTurbulence",
    "scale_lengths",
    "intensities",
    "spectrum_u",
    "spectrum_vw",
    "transition_u",
    "transition_vw",
    "FT",
    "KNOT",
]

FT = 0.3048  #: metres per foot
KNOT = 1852.0 / 3600.0  #: metres per second per knot

_LOW_ALT_FT = 1000.0
_HIGH_ALT_FT = 2000.0
_MIN_ALT_FT = 10.0
_HIGH_SCALE_FT = 1750.0

# Probability-of-exceedance table (MIL-F-8785C fig. 10 / MIL-HDBK-1797), sigma in ft/s.
_POE_ALT_FT = np.array([500.0, 1750.0, 3750.0, 7500.0, 15000.0, 25000.0, 35000.0])
_POE_SIGMA_FTPS = {
    "light": np.array([6.6, 6.9, 7.4, 6.7, 4.6, 2.7, 0.4]),
    "moderate": np.array([8.6, 9.6, 10.6, 10.1, 8.0, 6.6, 5.0]),
    "severe": np.array([15.6, 17.6, 23.0, 23.6, 22.1, 20.0, 16.0]),
}
# Wind speed at 20 ft for the low-altitude model, knots.
_W20_KT = {"light": 15.0, "moderate": 30.0, "severe": 45.0}


class Intensity(str, Enum):
    """Turbulence level (``none`` switches turbulence off)."""

    NONE = "none"
    LIGHT = "light"
    MODERATE = "moderate"
    SEVERE = "severe"

    @classmethod
    def parse(cls, value: "str | Intensity") -> "Intensity":
        """Intensity from its name; a clear error lists the accepted names."""
        if isinstance(value, Intensity):
            return value
        try:
            return cls(str(value).lower())
        except ValueError:
            names = ", ".join(i.value for i in cls)
            raise ValueError(f"unknown turbulence level {value!r}; expected one of: {names}") from None


def _low_alt(h_ft: np.ndarray, w20_ftps: float):
    den = 0.177 + 0.000823 * h_ft
    L_w = h_ft
    L_uv = h_ft / den**1.2
    s_w = 0.1 * w20_ftps
    s_uv = s_w / den**0.4
    return L_uv, L_w, s_uv, s_w * np.ones_like(h_ft)


def _profile_ft(altitude_m, level: Intensity):
    """Scale lengths (ft) and intensities (ft/s) at altitude(s) in metres."""
    h = np.maximum(np.asarray(altitude_m, dtype=float) / FT, _MIN_ALT_FT)
    if level is Intensity.NONE:
        z = np.zeros_like(h)
        L_lo_uv, L_lo_w, _, _ = _low_alt(np.minimum(h, _LOW_ALT_FT), 0.0)
        L_uv = np.where(h <= _LOW_ALT_FT, L_lo_uv, _HIGH_SCALE_FT)
        L_w = np.where(h <= _LOW_ALT_FT, L_lo_w, _HIGH_SCALE_FT)
        return L_uv, L_w, z, z
    w20 = _W20_KT[level.value] * KNOT / FT
    hl = np.minimum(h, _LOW_ALT_FT)
    L_lo_uv, L_lo_w, s_lo_uv, s_lo_w = _low_alt(hl, w20)
    hh = np.maximum(h, _HIGH_ALT_FT)
    s_hi = np.interp(hh, _POE_ALT_FT, _POE_SIGMA_FTPS[level.value])
    L_hi = np.full_like(h, _HIGH_SCALE_FT)
    # Linear interpolation between the 1000 ft and 2000 ft values.
    L1uv, L1w, s1uv, s1w = _low_alt(np.array(_LOW_ALT_FT), w20)
    s2 = np.interp(_HIGH_ALT_FT, _POE_ALT_FT, _POE_SIGMA_FTPS[level.value])
    f = np.clip((h - _LOW_ALT_FT) / (_HIGH_ALT_FT - _LOW_ALT_FT), 0.0, 1.0)
    mid_L_uv = L1uv + f * (_HIGH_SCALE_FT - L1uv)
    mid_L_w = L1w + f * (_HIGH_SCALE_FT - L1w)
    mid_s_uv = s1uv + f * (s2 - s1uv)
    mid_s_w = s1w + f * (s2 - s1w)
    low = h <= _LOW_ALT_FT
    high = h >= _HIGH_ALT_FT
    L_uv = np.where(low, L_lo_uv, np.where(high, L_hi, mid_L_uv))
    L_w = np.where(low, L_lo_w, np.where(high, L_hi, mid_L_w))
    s_uv = np.where(low, s_lo_uv, np.where(high, s_hi, mid_s_uv))
    s_w = np.where(low, s_lo_w, np.where(high, s_hi, mid_s_w))
    return L_uv, L_w, s_uv, s_w


def scale_lengths(altitude_m, level: "str | Intensity" = "light"):
    """Dryden scale lengths ``(L_u, L_v, L_w)`` in metres at altitude(s) in metres.

    Low altitude (h < 1000 ft, h clipped at 10 ft): ``L_w = h``,
    ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2``; above 2000 ft all are 1750 ft;
    linear in between.
    """
    L_uv, L_w, _, _ = _profile_ft(altitude_m, Intensity.parse(level))
    return L_uv * FT, L_uv * FT, L_w * FT


def intensities(altitude_m, level: "str | Intensity" = "light"):
    """Dryden intensities ``(sigma_u, sigma_v, sigma_w)`` in m/s at altitude(s) in metres.

    Low altitude: ``sigma_w = 0.1 W20``, ``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4``;
    above 2000 ft from the probability-of-exceedance table; linear in between.
    """
    _, _, s_uv, s_w = _profile_ft(altitude_m, Intensity.parse(level))
    return s_uv * FT, s_uv * FT, s_w * FT


def spectrum_u(omega_spatial, sigma, L):
    """One-sided longitudinal spectrum ``Phi_u(Omega)``, Omega in rad/m."""
    W = np.asarray(omega_spatial, dtype=float)
    return sigma**2 * (2 * L / np.pi) / (1 + (L * W) ** 2)


def spectrum_vw(omega_spatial, sigma, L):
    """One-sided lateral/vertical spectrum ``Phi_v(Omega)`` (= ``Phi_w`` with its sigma, L)."""
    W = np.asarray(omega_spatial, dtype=float)
    return sigma**2 * (L / np.pi) * (1 + 3 * (L * W) ** 2) / (1 + (L * W) ** 2) ** 2


def transition_u(theta):
    """Normalised first-order transition and noise std for ``theta = V dt / L``."""
    phi = np.exp(-theta)
    return phi, np.sqrt(-np.expm1(-2 * theta))


def _vw_coefficients(theta):
    """Entries of the exact normalised second-order step for ``theta = V dt / L``.

    ``Phi = [[e + et, et], [-et, e - et]]`` with ``e = exp(-theta)``, ``et = e theta``,
    and the lower Cholesky factor ``[[l11, 0], [l21, l22]]`` of ``Q = I - Phi Phi^T``
    (written to avoid cancellation for small theta).
    """
    t = np.asarray(theta, dtype=float)
    e = np.exp(-t)
    et = e * t
    e2 = e * e
    one_m = -np.expm1(-2 * t)
    q11 = np.maximum(one_m - e2 * (2 * t + 2 * t * t), 0.0)
    q12 = e2 * (2 * t * t)
    q22 = one_m - e2 * (2 * t * t - 2 * t)
    l11 = np.sqrt(q11)
    l21 = np.divide(q12, l11, out=np.zeros_like(q12), where=l11 > 0)
    l22 = np.sqrt(np.maximum(q22 - l21 * l21, 0.0))
    return e, et, l11, l21, l22


def transition_vw(theta):
    """Normalised second-order transition ``Phi`` (..., 2, 2) and noise Cholesky factor.

    Exact for the critically damped shaping filter: ``Phi = e^{-t} [[1+t, t], [-t, 1-t]]``,
    noise covariance ``Q = I - Phi Phi^T`` (stationary covariance identity).
    """
    e, et, l11, l21, l22 = _vw_coefficients(theta)
    Phi = np.empty(np.shape(e) + (2, 2))
    Phi[..., 0, 0] = e + et
    Phi[..., 0, 1] = et
    Phi[..., 1, 0] = -et
    Phi[..., 1, 1] = e - et
    Lc = np.zeros_like(Phi)
    Lc[..., 0, 0] = l11
    Lc[..., 1, 0] = l21
    Lc[..., 1, 1] = l22
    return Phi, Lc


def _advance_vw(z1, z2, theta, xi1, xi2):
    """One exact normalised second-order step (:func:`transition_vw`), without building matrices."""
    e, et, l11, l21, l22 = _vw_coefficients(theta)
    n1 = (e + et) * z1 + et * z2 + l11 * xi1
    n2 = -et * z1 + (e - et) * z2 + l21 * xi1 + l22 * xi2
    return n1, n2


class _Streams:
    """Per-vehicle block-buffered streams of standard normals (chunk-invariant).

    Vehicle k's normals come from its own generator only, in order, whatever the
    others do; buffering is an implementation detail invisible in the output.
    """

    def __init__(self, rngs: list, block: int = 1024):
        self.rngs = rngs
        self.block = block
        self.buf = np.stack([r.standard_normal((block, 5)) for r in rngs])  # (n, block, 5)
        self.pos = np.zeros(len(rngs), dtype=np.int64)

    def take(self, idx: np.ndarray) -> np.ndarray:
        empty = idx[self.pos[idx] >= self.block]
        for k in empty:
            self.buf[k] = self.rngs[k].standard_normal((self.block, 5))
            self.pos[k] = 0
        rows = self.buf[idx, self.pos[idx]]
        self.pos[idx] += 1
        return rows


class DrydenTurbulence:
    """Independent Dryden realisations for ``n`` vehicles, stepped in time.

    Each vehicle has its own random stream derived from ``(seed, vehicle index)``, so
    a vehicle's realisation does not depend on how many others fly. The filter state
    starts from its stationary distribution and persists between calls: one long call
    equals the same steps taken in chunks.

    Parameters
    ----------
    level : str or Intensity
        ``none``, ``light``, ``moderate`` or ``severe``.
    n : int
        Number of vehicles.
    seed : int
        Base seed of the realisations.
    """

    def __init__(self, level: "str | Intensity", n: int, seed: int = 0, ids=None):
        self.level = Intensity.parse(level)
        if n < 1:
            raise ValueError(f"number of vehicles must be at least 1, got {n}")
        self.n = int(n)
        self.seed = int(seed)
        self.ids = tuple(range(self.n)) if ids is None else tuple(int(i) for i in ids)
        if len(self.ids) != self.n:
            raise ValueError(f"ids: expected {self.n} vehicle indices, got {len(self.ids)}")
        # Vehicle k draws from the stream (seed, 2, ids[k]): independent of the others.
        self._streams = _Streams([np.random.default_rng(np.random.SeedSequence([self.seed, 2, i])) for i in self.ids])
        # Stationary start: the normalised state has identity covariance.
        self.z = self._streams.take(np.arange(self.n))  # (n, 5): u, v1, v2, w1, w2

    def current(self, altitude_m) -> np.ndarray:
        """Turbulence velocity ``(n, 3)`` in mean-wind axes (x along wind, y, z down), m/s."""
        _, _, s_uv, s_w = _profile_ft(np.broadcast_to(np.asarray(altitude_m, float), (self.n,)), self.level)
        return self._output(s_uv * FT, s_w * FT)

    def _output(self, s_uv, s_w) -> np.ndarray:
        z = self.z
        r3 = 0.5 * np.sqrt(3.0)
        return np.stack([s_uv * z[:, 0], s_uv * (0.5 * z[:, 1] + r3 * z[:, 2]), s_w * (0.5 * z[:, 3] + r3 * z[:, 4])],
                        axis=1)

    def step(self, altitude_m, airspeed, dt: float, active=None) -> np.ndarray:
        """Return the turbulence at the current state, then advance by ``dt``.

        Parameters
        ----------
        altitude_m, airspeed : array_like, shape (n,) or scalar
            Each vehicle's altitude (m, above the landing area) and airspeed (m/s) over
            the step; scale lengths and intensities are evaluated there.
        dt : float
            Step, s.
        active : array_like of bool, optional
            Vehicles to advance (others keep their state and consume no noise).

        Returns
        -------
        ndarray, shape (n, 3)
            Turbulence held over ``[t, t + dt)`` in mean-wind axes, m/s.
        """
        if not dt > 0:
            raise ValueError(f"turbulence step dt must be positive, got {dt}")
        h = np.broadcast_to(np.asarray(altitude_m, float), (self.n,))
        V = np.maximum(np.broadcast_to(np.asarray(airspeed, float), (self.n,)), 1e-3)
        L_uv, L_w, s_uv, s_w = _profile_ft(h, self.level)
        out = self._output(s_uv * FT, s_w * FT)
        if self.level is Intensity.NONE:
            return out
        act = np.ones(self.n, bool) if active is None else np.asarray(active, bool)
        idx = np.flatnonzero(act)
        if idx.size == 0:
            return out
        Luv, Lw = L_uv[idx] * FT, L_w[idx] * FT
        xi = self._streams.take(idx)
        Vi = V[idx]
        phi_u, q_u = transition_u(Vi * dt / Luv)
        z = self.z[idx]
        zn = np.empty_like(z)
        zn[:, 0] = phi_u * z[:, 0] + q_u * xi[:, 0]
        # v and w together: columns (v1, w1) and (v2, w2).
        theta = np.stack([Vi * dt / Luv, Vi * dt / Lw], axis=1)
        n1, n2 = _advance_vw(z[:, [1, 3]], z[:, [2, 4]], theta, xi[:, [1, 3]], xi[:, [2, 4]])
        zn[:, [1, 3]] = n1
        zn[:, [2, 4]] = n2
        self.z[idx] = zn
        return out

    def series(self, altitude_m: float, airspeed: float, duration: float, dt: float) -> np.ndarray:
        """A realisation at constant altitude and airspeed: ``(K, 4)`` rows ``t, u, v, w``.

        Uses vehicle 0's stream; ``K = round(duration / dt) + 1`` samples from t = 0.
        """
        k = int(round(duration / dt)) + 1
        out = np.empty((k, 4))
        for i in range(k):
            out[i, 0] = i * dt
            out[i, 1:] = self.step(altitude_m, airspeed, dt)[0]
        return out
