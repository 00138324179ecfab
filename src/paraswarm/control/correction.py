"""Moving-horizon correction of the kinematic model (seed paper eq. 26).

From the last ``N_real + 1`` measured partial states ``(x, y, h, psi)`` at ``T_track``
spacing, estimate ``lambda = (lambda_h, lambda_d)`` so that the kinematic model (eq. 10)
with ``v_h + lambda_h`` and ``v_d + lambda_d``, started at the first measurement
(``x_0 = C x_real``, the paper's known initial state), reproduces the others:

    min_lambda  sum_{l=1}^{N_real} ||x_l - x_real,l||_Qcor^2 + ||lambda||_Rcor^2.

The heading input on each interval is the measured heading change over it, so the
model's heading matches the measurements exactly, and eq. 10's positions are then affine
in ``lambda`` (and in a constant wind): eq. 26 is a regularised linear least-squares
problem, solved exactly. Its regressors are computed from the kinematic model itself
(:meth:`KinematicModel.propagate`, exact for a constant heading rate), with unit changes
of the parameters; nothing is re-derived here.

Optionally (``estimate_wind``, the paper's future work) the constant wind ``(w_x, w_y)``
is estimated jointly, as a correction to the known wind.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import lsq_linear

from ..models.kinematic import KinematicModel

__all__ = ["CorrectionSettings", "Correction", "correct_model"]


@dataclass(frozen=True)
class CorrectionSettings:
    """Settings of eq. 26.

    Attributes
    ----------
    horizon : int
        ``N_real``, intervals (``N_real + 1`` measurements).
    q_pos, q_alt : float
        ``Q_cor`` weights on horizontal position and altitude, 1/m^2.
    r_lambda : float
        ``R_cor`` weight on each correction, (s/m)^2 (applied per interval, as in eq. 26).
    estimate_wind : bool
        Also estimate the constant wind correction ``(dw_x, dw_y)`` (beyond the paper).
    r_wind : float
        Regularisation of the wind correction, (s/m)^2.
    lambda_bound : float or None
        Bound on ``|lambda_h|`` and ``|lambda_d|`` (m/s), making eq. 26 a box-constrained
        least-squares problem (beyond the paper): the persistent model error of a 5 %
        dispersion is a few tenths of a m/s, while a 10 s window in light turbulence
        above 600 m (sigma 2.2 m/s, 30 s correlation) can suggest +-6 m/s.
    """

    horizon: int = 10
    q_pos: float = 1.0
    q_alt: float = 1.0
    r_lambda: float = 0.01
    estimate_wind: bool = False
    r_wind: float = 0.1
    lambda_bound: float | None = 0.5

    def __post_init__(self):
        if self.lambda_bound is not None and not self.lambda_bound > 0:
            raise ValueError(f"CorrectionSettings.lambda_bound must be positive or None, got {self.lambda_bound}")
        if self.horizon < 1:
            raise ValueError(f"CorrectionSettings.horizon must be at least 1, got {self.horizon}")
        for name in ("q_pos", "q_alt", "r_lambda", "r_wind"):
            if getattr(self, name) < 0:
                raise ValueError(f"CorrectionSettings.{name} must be >= 0, got {getattr(self, name)}")


@dataclass
class Correction:
    """Result of eq. 26: the corrections and the corrected model."""

    lambda_h: float
    lambda_d: float
    wind_correction: tuple[float, float]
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
    if s.estimate_wind:
        cols.append(_positions(dataclasses.replace(base, w_x=base.w_x + 1.0), z, rates, dt) - p0)
        cols.append(_positions(dataclasses.replace(base, w_y=base.w_y + 1.0), z, rates, dt) - p0)
        reg += [s.r_wind, s.r_wind]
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
    if s.lambda_bound is None:
        theta, *_ = np.linalg.lstsq(A_reg, b_reg, rcond=None)
    elif not s.estimate_wind:
        # lambda_h enters only the x, y rows and lambda_d only the h rows: two separate
        # one-dimensional problems, whose bounded solutions are the clipped ones (exact).
        theta, *_ = np.linalg.lstsq(A_reg, b_reg, rcond=None)
        theta = np.clip(theta, -s.lambda_bound, s.lambda_bound)
    else:
        lo = np.full(A_reg.shape[1], -np.inf)
        lo[:2] = -s.lambda_bound
        theta = lsq_linear(A_reg, b_reg, bounds=(lo, -lo), method="bvls").x
    lam_h, lam_d = float(theta[0]), float(theta[1])
    dw = (float(theta[2]), float(theta[3])) if s.estimate_wind else (0.0, 0.0)
    corrected = dataclasses.replace(model, lambda_h=lam_h, lambda_d=lam_d, w_x=model.w_x + dw[0],
                                    w_y=model.w_y + dw[1])
    resid = A @ theta - b
    return Correction(lambda_h=lam_h, lambda_d=lam_d, wind_correction=dw, model=corrected,
                      residual_rms_m=float(np.sqrt(np.mean(resid ** 2))), solve_time_s=time.perf_counter() - t0)
