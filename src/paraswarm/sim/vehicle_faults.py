"""The injected vehicle faults as the truth simulator flies them (beyond the paper).

``controls-stuck``: the vehicle's lines hold the fault's deflections whatever it is
commanded; ``canopy``: a partly open canopy sinks faster (:func:`canopy_params`) and
flies the symmetric part of its commands only. Both act on the vehicle, so they live
with the truth simulator; the closed loop's agents and coordinator learn of them only
through what they measure.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..models.params import ParafoilParams
from ..models.trim import glide

__all__ = ["VEHICLE_KINDS", "VehicleFaults", "canopy_params"]

#: The fault kinds that act on the vehicle (:mod:`paraswarm.scenario.faults`).
VEHICLE_KINDS = ("controls-stuck", "canopy")


def canopy_params(params: ParafoilParams, sink_factor: float, brake: float = 0.25) -> ParafoilParams:
    """A partly open canopy: the canopy area reduced so that the straight glide at
    ``brake`` sinks ``sink_factor`` times faster than with ``params`` (the area found by
    a root search on the 6-DOF trim), and no moments from the asymmetric deflection (it
    does not steer)."""
    from scipy.optimize import brentq

    base = glide(params, brake).sink_rate
    if sink_factor == 1.0:
        area = params.S_p
    else:
        def excess(scale):
            return glide(dataclasses.replace(params, S_p=params.S_p * scale), brake).sink_rate - sink_factor * base
        area = params.S_p * brentq(excess, 0.5 / sink_factor ** 2, 1.0, xtol=1e-6)
    return dataclasses.replace(params, S_p=area, C_ldeltaa=0.0, C_ndeltaa=0.0)


class VehicleFaults:
    """The vehicle faults of one flight.

    Parameters
    ----------
    faults : sequence of FaultSpec
        The scenario's faults (:class:`~paraswarm.scenario.faults.FaultSpec`); those of
        other kinds than :data:`VEHICLE_KINDS` are ignored.
    ids : sequence of int
        The scenario's 0-based parafoil id of each simulated vehicle.
    brake : float
        The trim brake at which a ``canopy`` fault's sink factor holds.
    """

    def __init__(self, faults, ids, brake: float = 0.25):
        self.faults = tuple(f for f in faults if f.kind in VEHICLE_KINDS)
        self.ids = [int(a) for a in ids]
        self.brake = float(brake)
        self._started: set[int] = set()
        self._ended: set[int] = set()
        self._healthy: dict[int, ParafoilParams] = {}  # a torn canopy's vehicle: its parameters before

    def __bool__(self) -> bool:
        return bool(self.faults)

    def update(self, t: float, sim) -> None:
        """At time ``t``: give a ``canopy`` fault's vehicle of ``sim`` its degraded canopy
        when the fault starts and its healthy one back when it ends."""
        for k, f in enumerate(self.faults):
            if f.kind != "canopy" or f.agent not in self.ids:
                continue
            i = self.ids.index(f.agent)
            if k not in self._started and t >= f.t_start_s - 1e-9:
                self._started.add(k)
                self._healthy[i] = sim.params[i]
                sim.set_params(i, canopy_params(sim.params[i], f.param("sink_factor"), self.brake))
            if k in self._started and k not in self._ended and t >= f.t_end_s - 1e-9:
                self._ended.add(k)
                sim.set_params(i, self._healthy.pop(i))

    def controls(self, agent: int, t: float, u_lr) -> np.ndarray:
        """The deflections parafoil ``agent`` flies at ``t`` when commanded ``u_lr``: stuck
        lines fly theirs; a partly open canopy flies the symmetric part only."""
        u = np.asarray(u_lr, dtype=float).copy()
        active = [f for f in self.faults if f.hits(agent) and f.active(t)]
        for f in active:
            if f.kind == "controls-stuck":
                u = np.array([f.param("delta_l"), f.param("delta_r")])
        if any(f.kind == "canopy" for f in active):
            u[:] = u.min()
        return u
