"""The wind observer's command-line options, shared by ``bench/paper.py`` and
``bench/closed_loop.py`` (:class:`~paraswarm.control.nmpc.NMPCSettings`'s ``wind_observer_*``
and :attr:`~paraswarm.coordination.agent.AgentSettings.planning_wind_ceiling_m`)."""

from __future__ import annotations

import argparse

from paraswarm.control.nmpc import NMPCSettings


def add_wind_observer_args(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--wind-observer", type=float, default=None, help="NMPCSettings.wind_observer_s, s (0: off)")
    ap.add_argument("--wind-observer-ceiling", type=float, default=None, help="NMPCSettings.wind_observer_ceiling_m, m")
    ap.add_argument("--wind-observer-axes", type=int, default=None, help="NMPCSettings.wind_observer_axes")
    ap.add_argument("--wind-observer-hold", action="store_true", help="hold the gust (no Dryden decay)")
    ap.add_argument("--planning-wind-ceiling", type=float, default=None,
                    help="AgentSettings.planning_wind_ceiling_m, m (0: plan in the known wind)")


def wind_observer_settings(args: argparse.Namespace) -> dict:
    """``AgentSettings`` keyword arguments for the options given (none: the defaults)."""
    nmpc_kw = {name: value for name, value in (
        ("wind_observer_s", args.wind_observer), ("wind_observer_ceiling_m", args.wind_observer_ceiling),
        ("wind_observer_axes", args.wind_observer_axes),
        ("wind_observer_decay", False if args.wind_observer_hold else None)) if value is not None}
    kw = {"nmpc": NMPCSettings(**nmpc_kw)} if nmpc_kw else {}
    if args.planning_wind_ceiling is not None:
        kw["planning_wind_ceiling_m"] = args.planning_wind_ceiling
    return kw
