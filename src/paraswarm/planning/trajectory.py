"""A planned kinematic trajectory, evaluable at any absolute time.

The collocation solution is kept exactly as computed: on element k the state is the
Radau polynomial through the element's nodes and the heading rate is the element's
constant. Later layers sample it on common absolute clocks (conflict detection every
0.1 s, NMPC references every control period).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .collocation import RadauBasis

__all__ = ["KinematicTrajectory"]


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
