"""The agent's state estimate from noisy, late navigation measurements (beyond the seed
paper, whose agents know their state exactly).

A complementary filter per channel, run at every control period on the measured 12-state
``z`` (``[navigation]`` of the scenario: the sensor's error levels, known to the
designer like the turbulence level):

* latency: the measurement, ``latency_s`` old, is carried forward to now along its own
  ground velocity and Euler-angle rates (first order);
* position: the previous estimate carried over the period by the mean of the two
  measured ground velocities (trapezoidal), then ``K_p`` of the way to the measurement;
* attitude: the previous estimate carried by the mean of the two measured Euler-angle
  rates (the body rates are measured exactly), then ``K_a`` of the way;
* body velocity and rates: as measured.

The gains are the steady-state Kalman gains of a random walk whose step is the
prediction's error ``q`` per period and whose measurement error is ``r``:
``P = q^2 / 2 + sqrt(q^4 / 4 + q^2 r^2)``, ``K = P / (P + r^2)``. For the position,
``q`` is the measured ground velocity's error over the period (its own noise and the
attitude error's share of the airspeed, in quadrature) plus ``estimation.position_process_m``;
for the attitude, ``estimation.attitude_process_deg`` (the trapezoid's error on rates that
change within the period).
"""

from __future__ import annotations

import math

import numpy as np

from ..models.sixdof import ground_velocity

__all__ = ["NavigationFilter", "steady_gain", "euler_rates"]


def steady_gain(q: float, r: float) -> float:
    """Steady-state Kalman gain of a random walk with step std ``q`` and measurement std ``r``."""
    if r <= 0:
        return 1.0
    if q <= 0:
        return 0.0
    p = q * q / 2 + math.sqrt(q**4 / 4 + q * q * r * r)
    return p / (p + r * r)


def euler_rates(x) -> np.ndarray:
    """``(phi', theta', psi')`` of states ``x`` (12,) from the body rates (3-2-1 Euler angles)."""
    phi, theta = x[3], x[4]
    p, q, r = x[9], x[10], x[11]
    sf, cf = math.sin(phi), math.cos(phi)
    ct = max(math.cos(theta), 1e-6)
    return np.array([p + math.tan(theta) * (q * sf + r * cf), q * cf - r * sf, (q * sf + r * cf) / ct])


class NavigationFilter:
    """One agent's state estimate (see the module docstring).

    Parameters
    ----------
    navigation : NavigationSpec
        The sensor's error levels and latency.
    period_s : float
        The control period, s.
    airspeed : float
        The nominal airspeed (the attitude error's share of the velocity), m/s.
    position_process_m, attitude_process_deg : float
        The prediction's own error per period.
    """

    def __init__(self, navigation, period_s: float, airspeed: float, position_process_m: float = 0.2,
                 attitude_process_deg: float = 0.5):
        self.nav = navigation
        self.period_s = float(period_s)
        sa = math.radians(navigation.attitude_std_deg)
        q_p = math.hypot(navigation.velocity_std_mps, airspeed * sa) * self.period_s + position_process_m
        self.k_position = steady_gain(q_p, navigation.position_std_m)
        self.k_attitude = steady_gain(math.radians(attitude_process_deg), sa)
        self.last: tuple[float, np.ndarray, np.ndarray] | None = None  # (t, estimate, compensated measurement)

    @property
    def exact(self) -> bool:
        """The measurements are exact: the filter passes them through."""
        return self.nav.exact

    def update(self, t: float, z) -> np.ndarray:
        """The estimate at ``t`` from the measurement ``z`` (12,) (the same ``t`` again
        returns the same estimate)."""
        z = np.asarray(z, dtype=float)
        if self.exact:
            return z
        if self.last is not None and abs(t - self.last[0]) < 1e-9:
            return self.last[1].copy()
        L = self.nav.latency_s
        zc = z.copy()
        if L > 0:
            zc[0:3] += ground_velocity(z) * L
            zc[3:6] += euler_rates(z) * L
        est = zc.copy()
        if self.last is not None:
            t0, prev, zprev = self.last
            dt = t - t0
            if 0 < dt <= 2.0 * self.period_s + 1e-9:
                pos = prev[0:3] + 0.5 * (ground_velocity(zprev) + ground_velocity(zc)) * dt
                att = prev[3:6] + 0.5 * (euler_rates(zprev) + euler_rates(zc)) * dt
                d_att = (zc[3:6] - att + math.pi) % (2 * math.pi) - math.pi  # heading not wrapped
                est[0:3] = pos + self.k_position * (zc[0:3] - pos)
                est[3:6] = att + self.k_attitude * d_att
        self.last = (float(t), est.copy(), zc)
        return est
