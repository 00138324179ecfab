"""One turbulence field that every vehicle flies through (beyond the seed paper).

The seed's world gives every vehicle its own Dryden realisation (:mod:`.dryden`): two
vehicles 20 m apart meet independent gusts. Here the turbulence is one frozen random
field in air-mass coordinates, carried by the mean wind (Taylor's hypothesis), that
every vehicle samples at its own position, so nearby vehicles meet nearly the same
gust and distant ones independent gusts.

Construction. At a scale length ``L`` the field is a sum of ``M`` random Fourier modes
(Kraichnan's method) of a homogeneous, isotropic, divergence-free velocity field with
the energy spectrum whose longitudinal correlation is Dryden's ``f(r) = exp(-r / L)``::

    E(k) = (8 / pi) L (L k)^4 / (1 + (L k)^2)^3          (unit intensity)

Along any straight path its longitudinal component has Dryden's ``Phi_u`` and its
transverse components Dryden's ``Phi_v`` (:func:`.dryden.spectrum_u`,
:func:`.dryden.spectrum_vw`); between two points ``r`` apart the longitudinal
correlation is ``exp(-r/L)`` and the transverse one ``(1 - r / (2 L)) exp(-r/L)``.
Mode ``m`` has wavenumber ``k_m`` drawn stratified from the normalised ``E`` (equal energy
per mode, inverse of the closed-form cumulative
``G(x) = (3 arctan x - x (5 x^2 + 3) / (1 + x^2)^2) / pi``), a direction uniform on the
sphere, and Gaussian amplitudes normal to it.

Heights. The standard's scale lengths and intensities change with height
(:func:`.dryden.scale_lengths`, :func:`.dryden.intensities`). The field is built on a
geometric ladder of scale lengths (ratio :data:`BAND_RATIO`), one independent modal
field per rung; at height ``h`` the two rungs around ``L(h)`` are blended with weights
``sqrt(1 - f)`` and ``sqrt(f)`` (``f`` the position of ``log L(h)`` between them), which
keeps the variance and gives the spectrum ``(1 - f) Phi(L_b) + f Phi(L_b+1)``. The
``u`` and ``v`` components are the ``x`` and ``y`` components of one field on the ladder of
``L_u = L_v``; ``w`` is the vertical component of an independent field on the ladder of
``L_w`` (at low altitude the standard's ``L_w`` differs from ``L_u``). Each component is
scaled by its intensity at the vehicle's height. Along a path along the mean wind the
three components therefore have the standard's three spectra; the field is exactly
isotropic and divergence-free above 2000 ft, where the standard's three scale lengths
agree.
"""

from __future__ import annotations

import numpy as np

from .dryden import FT, Intensity, _profile_ft

__all__ = ["SharedTurbulence", "energy_cdf", "BAND_RATIO", "MODES"]

BAND_RATIO = 1.2  #: ratio of neighbouring scale lengths on the ladder
MODES = 512  #: Fourier modes per rung
_K_MIN, _K_MAX = 1e-3, 1e4  # wavenumber range sampled, in units of 1/L


def energy_cdf(x):
    """Fraction of the variance below the normalised wavenumber ``x = k L`` (closed form)."""
    x = np.asarray(x, dtype=float)
    g = (3.0 * np.arctan(x) - x * (5.0 * x**2 + 3.0) / (1.0 + x**2) ** 2) / np.pi
    return g / 1.5


def _wavenumbers(u: np.ndarray) -> np.ndarray:
    """Normalised wavenumbers ``k L`` at cumulative energy fractions ``u`` (inverse CDF)."""
    grid = np.geomspace(_K_MIN, _K_MAX, 4001)
    cdf = energy_cdf(grid)
    return np.exp(np.interp(u, cdf, np.log(grid)))


class _Ladder:
    """Independent modal fields at scale lengths ``L0 * BAND_RATIO ** b``, ``b = 0 .. B-1``.

    ``comps`` selects the velocity components kept (0 = x, 1 = y, 2 = z).
    """

    def __init__(self, L_min: float, L_max: float, comps: tuple, rng_seed: tuple, modes: int):
        self.L0 = float(L_min) / BAND_RATIO
        nb = int(np.ceil(np.log(L_max / self.L0) / np.log(BAND_RATIO))) + 2
        self.nb = nb
        self.comps = comps
        self.K = np.empty((nb, modes, 3))
        self.A = np.empty((nb, modes, len(comps)))
        self.B = np.empty((nb, modes, len(comps)))
        for b in range(nb):
            rng = np.random.default_rng(np.random.SeedSequence(list(rng_seed) + [b]))
            L = self.L0 * BAND_RATIO**b
            kl = _wavenumbers((np.arange(modes) + rng.random(modes)) / modes)
            d = rng.standard_normal((modes, 3))
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            # Two unit vectors normal to each direction.
            t = np.where(np.abs(d[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
            e1 = np.cross(d, t)
            e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
            e2 = np.cross(d, e1)
            c = np.sqrt(1.5 / modes)  # equal energy 1.5 / M per mode: unit variance per component
            g = rng.standard_normal((modes, 4)) * c
            a = g[:, :1] * e1 + g[:, 1:2] * e2
            bb = g[:, 2:3] * e1 + g[:, 3:4] * e2
            self.K[b] = d * (kl / L)[:, None]
            self.A[b] = a[:, comps]
            self.B[b] = bb[:, comps]

    def rungs(self, L: np.ndarray):
        """Lower rung index and blend fraction for scale lengths ``L``."""
        s = np.log(np.asarray(L, float) / self.L0) / np.log(BAND_RATIO)
        s = np.clip(s, 0.0, self.nb - 1 - 1e-9)
        b = np.floor(s).astype(int)
        return b, s - b

    def at(self, xi: np.ndarray, L: np.ndarray) -> np.ndarray:
        """Unit-intensity field ``(n, len(comps))`` at air-mass points ``xi (n, 3)`` for local scales ``L``."""
        b, f = self.rungs(L)
        out = np.zeros((xi.shape[0], len(self.comps)))
        for rung, wgt in ((b, np.sqrt(1.0 - f)), (b + 1, np.sqrt(f))):
            ph = np.matmul(self.K[rung], xi[:, :, None])[:, :, 0]
            val = (np.matmul(np.cos(ph)[:, None, :], self.A[rung])
                   + np.matmul(np.sin(ph)[:, None, :], self.B[rung]))[:, 0]
            out += wgt[:, None] * val
        return out


class SharedTurbulence:
    """One frozen Dryden field for every vehicle, sampled at the vehicles' positions.

    Parameters
    ----------
    level : str or Intensity
        ``none``, ``light``, ``moderate`` or ``severe``.
    n : int
        Number of vehicles.
    seed : int
        Seed of the field (one field per seed, whatever the number of vehicles).
    modes : int
        Fourier modes per rung of the scale ladder.
    """

    def __init__(self, level: "str | Intensity", n: int, seed: int = 0, modes: int = MODES):
        self.level = Intensity.parse(level)
        if n < 1:
            raise ValueError(f"number of vehicles must be at least 1, got {n}")
        if modes < 16:
            raise ValueError(f"modes must be at least 16, got {modes}")
        self.n = int(n)
        self.seed = int(seed)
        h = np.geomspace(0.1, 20000.0, 400)
        L_uv, L_w, _, _ = _profile_ft(h, self.level)
        self.uv = _Ladder(L_uv.min() * FT, L_uv.max() * FT, (0, 1), (self.seed, 7, 0), modes)
        self.w = _Ladder(L_w.min() * FT, L_w.max() * FT, (2,), (self.seed, 7, 1), modes)

    def at(self, xi, altitude_m) -> np.ndarray:
        """Turbulence ``(m, 3)`` (mean-wind axes: x, y, z down), m/s, at air-mass points.

        Parameters
        ----------
        xi : array_like, shape (m, 3)
            Points in air-mass coordinates ``(x, y, z down)``, m: a ground position less
            the mean wind's displacement since the field was frozen.
        altitude_m : array_like, shape (m,)
            Height above the landing area at those points, m (sets the scale lengths
            and intensities).
        """
        xi = np.atleast_2d(np.asarray(xi, dtype=float))
        h = np.broadcast_to(np.asarray(altitude_m, float), (xi.shape[0],))
        L_uv, L_w, s_uv, s_w = _profile_ft(h, self.level)
        if self.level is Intensity.NONE:
            return np.zeros((xi.shape[0], 3))
        uv = self.uv.at(xi, L_uv * FT)
        w = self.w.at(xi, L_w * FT)
        return np.column_stack([s_uv * FT * uv[:, 0], s_uv * FT * uv[:, 1], s_w * FT * w[:, 0]])
