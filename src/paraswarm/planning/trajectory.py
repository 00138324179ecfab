"""A planned kinematic trajectory, evaluable at any absolute time.

The collocation solution is kept exactly as computed: on element k the state is the
Radau polynomial through the element's nodes and the heading rate is the element's
constant. Later layers sample it on common absolute clocks (conflict detection every
0.1 s, NMPC references every control period).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .collocation import RadauBasis

__all__ = ["KinematicTrajectory", "straight_trajectory", "turning_trajectory"]


@dataclass
class KinematicTrajectory:
    """Kinematic states ``(x, y, h, psi)`` and heading rate over ``[t0, t0 + duration]``.

    Attributes
    ----------
    t0 : float
        Absolute start time, s.
    duration : float
        Flight time to the end, s.
    nodes : ndarray (K d + 1, 4)
        Collocation node states (start, then d nodes per element).
    controls : ndarray (K,)
        Heading rate on each element, rad/s.
    basis : RadauBasis
    """

    t0: float
    duration: float
    nodes: np.ndarray
    controls: np.ndarray
    basis: RadauBasis
    _clock_cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __getstate__(self):  # the clock samples are a cache: not sent between processes
        state = dict(self.__dict__)
        state["_clock_cache"] = {}
        return state

    def on_clock(self, dt: float) -> tuple[int, np.ndarray]:
        """Positions at the absolute clock times ``k dt`` of the airborne span (cached).

        Returns ``(k0, pos)``: the first tick index ``k0`` and the (K, 3) positions at
        ``t = (k0 + m) dt``, for every tick with ``t0 - 1e-9 <= t <= t_final + 1e-9``.
        The nodes are taken as fixed after construction (the cache is not invalidated).
        """
        hit = self._clock_cache.get(dt)
        if hit is None:
            lo = int(np.floor(self.t0 / dt)) - 1
            hi = int(np.ceil(self.t_final / dt)) + 1
            k = np.arange(lo, hi + 1)
            t = k * dt
            k = k[(t >= self.t0 - 1e-9) & (t <= self.t_final + 1e-9)]
            pos = self.state(k * dt)[:, :3] if k.size else np.zeros((0, 3))
            hit = (int(k[0]) if k.size else 0, pos)
            self._clock_cache[dt] = hit
        return hit

    @property
    def elements(self) -> int:
        return len(self.controls)

    @property
    def t_final(self) -> float:
        """Absolute end time (touchdown on the plan), s."""
        return self.t0 + self.duration

    @property
    def breakpoints(self) -> np.ndarray:
        """Absolute times of the element boundaries (where the control may jump)."""
        return self.t0 + np.linspace(0.0, self.duration, self.elements + 1)

    def _locate(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        s = (t - self.t0) / self.duration * self.elements
        k = np.clip(np.floor(s + 1e-9).astype(int), 0, self.elements - 1)  # breakpoints belong right
        return t, k, s - k

    def state(self, t) -> np.ndarray:
        """States at absolute time(s) ``t`` (clamped to the trajectory's span): (n, 4)."""
        t, k, frac = self._locate(np.clip(t, self.t0, self.t_final))
        d = self.basis.degree
        L = self.basis.weights(frac)  # (n, d + 1)
        idx = k[:, None] * d + np.arange(d + 1)[None, :]
        return np.einsum("nr,nrc->nc", L, self.nodes[idx])

    def control(self, t) -> np.ndarray:
        """Heading rate in force at absolute time(s) ``t`` (right-continuous)."""
        t, k, _ = self._locate(t)
        u = self.controls[k].copy()
        u[(t < self.t0) | (t > self.t_final)] = 0.0
        return u

    def sample(self, max_dt: float = 1.0, start: float | None = None) -> dict:
        """Samples at most ``max_dt`` apart including every control discontinuity.

        Returns ``t``, ``x``, ``y``, ``h``, ``psi`` and ``u_psi`` lists; ``u_psi[k]`` is
        the control applied on ``[t[k], t[k+1])`` (the last entry repeats the final one).
        """
        t_start = self.t0 if start is None else max(start, self.t0)
        bps = self.breakpoints
        ts = [t_start]
        for a, b in zip(bps[:-1], bps[1:]):
            if b <= t_start:
                continue
            a = max(a, t_start)
            n = max(1, int(np.ceil((b - a) / max_dt - 1e-9)))
            ts.extend(np.linspace(a, b, n + 1)[1:].tolist())
        t = np.array(ts)
        X = self.state(t)
        u = self.control(t)
        u[-1] = self.controls[-1]
        return {"t": t.tolist(), "x": X[:, 0].tolist(), "y": X[:, 1].tolist(), "h": X[:, 2].tolist(),
                "psi": X[:, 3].tolist(), "u_psi": u.tolist()}


def _descent_nodes(name: str, position, velocity, z_f: float, basis: RadauBasis, elements: int):
    """``(p0, v, duration, t)`` of a descent at the constant sink of ``velocity`` from
    ``position`` down to ``z_f``: the start, the velocity, the time to ``z_f`` and the
    times (from the start) of the collocation nodes of ``elements`` equal elements.

    Raises
    ------
    ValueError
        The velocity does not sink or the position is not above ``z_f`` (named ``name``).
    """
    p0 = np.asarray(position, dtype=float).reshape(3)
    v = np.asarray(velocity, dtype=float).reshape(3)
    if not v[2] < 0:
        raise ValueError(f"{name}: the velocity must sink (h rate < 0), got {v[2]} m/s")
    if not p0[2] > z_f:
        raise ValueError(f"{name}: the start altitude {p0[2]} m must be above z_f = {z_f} m")
    duration = (p0[2] - z_f) / -v[2]
    s = (np.arange(elements)[:, None] + basis.tau[None, 1:]).ravel() / elements
    return p0, v, duration, np.concatenate([[0.0], s]) * duration


def turning_trajectory(t0: float, position, velocity, z_f: float, basis: RadauBasis, wind=(0.0, 0.0),
                       turn_rate: float = 0.0, elements: int = 24) -> KinematicTrajectory:
    """The glide of a vehicle that holds its controls (beyond the paper: the prediction of
    a vehicle known only by its beacon): from ``position`` (x, y, h; m) at ``t0`` (s), its
    velocity over the air (the ground ``velocity`` less the horizontal ``wind``, m/s)
    turning at the constant ``turn_rate`` (rad/s), carried by the wind, sinking at the
    ground velocity's constant rate, down to the altitude ``z_f``. With ``turn_rate`` 0 it
    is :func:`straight_trajectory`; a circle is sampled at the collocation nodes of
    ``elements`` elements (interpolated between them).

    Raises
    ------
    ValueError
        The velocity does not sink or the position is not above ``z_f``.
    """
    omega = float(turn_rate)
    if abs(omega) < 1e-9:
        return straight_trajectory(t0, position, velocity, z_f, basis, elements=1)
    p0, v, duration, t = _descent_nodes("turning_trajectory", position, velocity, z_f, basis, elements)
    w = np.asarray(wind, dtype=float).reshape(2)
    va = v[:2] - w
    c, sn = np.cos(omega * t), np.sin(omega * t)
    # integral of R(omega tau) va over [0, t]
    ix = (sn * va[0] - (1.0 - c) * va[1]) / omega
    iy = ((1.0 - c) * va[0] + sn * va[1]) / omega
    pos = np.column_stack([p0[0] + w[0] * t + ix, p0[1] + w[1] * t + iy, p0[2] + v[2] * t])
    psi = np.arctan2(va[1], va[0]) + omega * t
    nodes = np.column_stack([pos, psi])
    return KinematicTrajectory(t0=float(t0), duration=float(duration), nodes=nodes,
                               controls=np.full(elements, omega), basis=basis)


def straight_trajectory(t0: float, position, velocity, z_f: float, basis: RadauBasis,
                        elements: int = 1) -> KinematicTrajectory:
    """A straight glide from ``position`` (x, y, h; m) at ``t0`` (s) with the constant
    ground ``velocity`` (x, y, h rates; m/s, sinking) down to the altitude ``z_f``
    (beyond the paper: the prediction of a vehicle known only by its position and
    velocity). Exact on the collocation basis (a linear function is a polynomial of
    every degree); the heading is the ground track's.

    Raises
    ------
    ValueError
        The velocity does not sink (it would never reach ``z_f``) or the position is
        not above ``z_f``.
    """
    p0, v, duration, t = _descent_nodes("straight_trajectory", position, velocity, z_f, basis, elements)
    pos = p0[None, :] + t[:, None] * v[None, :]
    psi = np.full((t.size, 1), float(np.arctan2(v[1], v[0])))
    nodes = np.hstack([pos, psi])
    return KinematicTrajectory(t0=float(t0), duration=float(duration), nodes=nodes, controls=np.zeros(elements),
                               basis=basis)
