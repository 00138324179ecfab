"""The comparison flights of a run: the same seed without correction (the paper's Fig. 11)
and without any collision avoidance in flight (Fig. 14)."""

from __future__ import annotations

from ..settings import Settings
from .coordinated import RunResult, fly

__all__ = ["comparison_settings", "fly_comparisons"]


def comparison_settings(tree: Settings, n_flown: int) -> dict[str, Settings]:
    """The settings of each comparison flight of a run with settings ``tree`` flying
    ``n_flown`` parafoils: ``no_correction`` (eq. 26 off) when the run corrects, and
    ``no_replan`` (no replanning, no NMPC separation term) when it replans among others.
    Neither re-checks the pricing nor solves the centralized baseline."""
    quiet = {"verify_pricing": False, "compare_centralized": False}
    out = {}
    if tree.correction.enabled:
        out["no_correction"] = tree.replace(correction={"enabled": False}, run=quiet)
    if tree.run.replanning and n_flown > 1:
        out["no_replan"] = tree.replace(run={**quiet, "replanning": False, "neighbour_radius_m": 0.0})
    return out


def fly_comparisons(sc, seed: int, tree: Settings, only=None, progress=None,
                    done=None) -> tuple[dict[str, RunResult], bool]:
    """Fly the comparison flights of :func:`comparison_settings`.

    Parameters
    ----------
    sc : Scenario
    seed : int
    tree : Settings
        The main run's settings.
    only : sequence of int, optional
        The flown agents (0-based), as in the main run.
    progress : callable, optional
        ``progress(label)`` returns the progress callback of the flight ``label``.
    done : callable, optional
        Called after each flight (ends a progress line).

    Returns
    -------
    (dict, bool)
        The flights by name, and False when one was interrupted (the flights after it
        are not flown).
    """
    n_flown = sc.n if only is None else len(set(only))
    out = {}
    for name, st in comparison_settings(tree, n_flown).items():
        cb = progress(f"comparison {name.replace('_', ' ')}") if progress is not None else None
        res = fly(sc, seed, st, only=only, progress=cb)
        if done is not None:
            done()
        if not res.complete:
            return out, False
        out[name] = res
    return out, True
