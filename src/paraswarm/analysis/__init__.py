"""Analyses of flown runs (beyond the paper): questions asked of a flight after it landed.

:mod:`.escape` is the escape oracle: for every pair that came within ``d_s``, whether
any full-authority coordinated manoeuvre of the two vehicles, flown in the run's own
truth turbulence, would have kept ``d_s`` (a miss of the algorithm) or none would (a
physical floor).
"""

from .escape import (
    MANOEUVRES,
    Flight,
    Manoeuvre,
    PairEscape,
    RunEscape,
    StartEscape,
    campaign_escapes,
    escape_run,
    flight_from_directory,
    flight_from_result,
    flight_from_simulator,
    truth_wind,
)

__all__ = ["MANOEUVRES", "Flight", "Manoeuvre", "PairEscape", "RunEscape", "StartEscape", "campaign_escapes",
           "escape_run", "flight_from_directory", "flight_from_result", "flight_from_simulator", "truth_wind"]
