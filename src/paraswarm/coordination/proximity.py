"""The coordinator's proximity policy: off-schedule re-plans for pairs closing in flight
(beyond the paper, whose gusts are otherwise met only at the next 0.1 Hz round).

Every control period the coordinator extrapolates each airborne pair's measured relative
motion ``run.proximity_horizon_s`` ahead (:func:`closing_pairs`). A pair predicted
within the trigger distance (``run.proximity_distance_m``, default ``d_s +
replan.buffer_m``) re-plans at once with the replanning that follows, under one of two
rules (``run.proximity_rule``):

- ``"distance"``: every such pair;
- ``"plan"``: only a pair predicted closer than its current plans bring it over the same
  look-ahead by ``run.proximity_plan_margin_m``, or within ``d_s +
  run.proximity_floor_m``, or whose plans themselves come within ``d_s +
  run.proximity_floor_m`` (:func:`strayed_pairs`).

An agent re-plans for proximity at most once per ``run.proximity_cooldown_s``, not before
``run.proximity_start_s``, not while it is due for its regular re-plan, and not below
``phases.replan_floor_m``.
"""

from __future__ import annotations

import numpy as np

from ..settings import RunSettings

__all__ = ["ProximityPolicy", "closing_pairs", "planned_min_distance", "strayed_pairs"]


def closing_pairs(pos, vel, idx, flown, horizon: float, d: float) -> list[tuple[int, int, float]]:
    """Pairs whose straight-line relative motion comes within ``d``.

    Parameters
    ----------
    pos, vel : (K, 3) arrays
        Measured positions (m) and ground velocities (m/s) of the vehicles ``idx``.
    idx : (K,) array of int
        Indices of those vehicles among the flown ones.
    flown : sequence of int
        Agent id of each flown vehicle.
    horizon : float
        Look-ahead, s.
    d : float
        Trigger distance, m.

    Returns
    -------
    list of (a, b, d_min)
        Agent ids ``a < b`` and the closest predicted distance, m.
    """
    dp = pos[:, None, :] - pos[None, :, :]
    dv = vel[:, None, :] - vel[None, :, :]
    vv = np.maximum(np.sum(dv * dv, axis=2), 1e-12)
    tau = np.clip(-np.sum(dp * dv, axis=2) / vv, 0.0, horizon)
    dmin = np.linalg.norm(dp + dv * tau[..., None], axis=2)
    i, j = np.nonzero(np.triu(dmin < d, 1))
    return [(flown[idx[a]], flown[idx[b]], float(dmin[a, b])) for a, b in zip(i, j)]


def planned_min_distance(trajs, a: int, b: int, t: float, horizon: float, samples: int = 21) -> float:
    """The least 3-D distance of agents ``a`` and ``b`` on their current plans over
    ``[t, t + horizon]``, m (each plan held at its end after touchdown); ``inf`` when a
    plan is missing or not finite (the rule then falls back to the distance alone)."""
    if a not in trajs or b not in trajs:
        return np.inf
    ts = t + np.linspace(0.0, horizon, samples)
    d = float(np.min(np.linalg.norm(trajs[a].state(ts)[:, :3] - trajs[b].state(ts)[:, :3], axis=1)))
    return d if np.isfinite(d) else np.inf


def strayed_pairs(pairs, trajs, t: float, horizon: float, d_s: float, margin: float, floor: float):
    """The ``"plan"`` rule: of the closing ``pairs`` ``(a, b, d_min)``, those predicted
    within ``d_s + floor``, or whose plans themselves come within ``d_s + floor`` over the
    look-ahead (an eq. 25 shortfall), or predicted closer by ``margin`` than their plans
    bring them."""
    out = []
    for a, b, dm in pairs:
        if dm < d_s + floor:  # the plans need not be looked at
            out.append((a, b, dm))
            continue
        planned = planned_min_distance(trajs, a, b, t, horizon)
        if planned < d_s + floor or dm < planned - margin:
            out.append((a, b, dm))
    return out


class ProximityPolicy:
    """Which agents re-plan off schedule at a control time (the module's rules).

    Parameters
    ----------
    settings : RunSettings
        ``proximity_*`` and ``replanning``.
    d_s, d_plan : float
        The safety distance and the distance planned for (``d_s + replan.buffer_m``), m.
    replan_floor_m : float
        ``phases.replan_floor_m``: agents lower than this above the landing area are not
        re-planned, m.
    """

    def __init__(self, settings: RunSettings, d_s: float, d_plan: float, replan_floor_m: float):
        self.settings = settings
        self.d_s, self.d_plan = float(d_s), float(d_plan)
        self.replan_floor_m = float(replan_floor_m)
        self.last: dict[int, float] = {}  # time of each agent's last proximity re-plan

    def active(self, t: float, n_above: int) -> bool:
        """Whether the policy looks at all at time ``t`` with ``n_above`` agents in the air."""
        s = self.settings
        return t >= s.proximity_start_s - 1e-9 and t > 0 and s.replanning and s.proximity_horizon_s > 0 \
            and n_above > 1

    def select(self, t: float, pos, vel, idx, flown, trajs, heights: dict, above, due) -> list[int]:
        """The agents to re-plan now, in increasing id.

        Parameters
        ----------
        t : float
            Control time, s.
        pos, vel, idx, flown
            As :func:`closing_pairs`.
        trajs : dict
            The coordinator's current plan of each agent.
        heights : dict
            Each airborne agent's height above the landing area, m.
        above : collection of int
            Agents still above the ground.
        due : collection of int
            Agents due for their regular re-plan now.
        """
        s = self.settings
        if not self.active(t, len(above)):
            return []
        d = s.proximity_distance_m or self.d_plan
        pairs = closing_pairs(pos, vel, idx, flown, s.proximity_horizon_s, d)
        if s.proximity_rule == "plan":
            pairs = strayed_pairs(pairs, trajs, t, s.proximity_horizon_s, self.d_s, s.proximity_plan_margin_m,
                                  s.proximity_floor_m)
        out = []
        for a in sorted({a for p in pairs for a in p[:2]}):
            eligible = a in above and a not in due and heights[a] >= self.replan_floor_m
            if eligible and t - self.last.get(a, -np.inf) >= s.proximity_cooldown_s - 1e-9:
                out.append(a)
                self.last[a] = t
        return out
