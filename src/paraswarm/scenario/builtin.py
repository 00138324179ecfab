"""Built-in scenarios.

``paper``: the seed paper's Section IV setup: the six parafoils of its Table 1
(``data/paper_table1.csv``, copied from ``shared/data``), known wind 3 m/s along +x,
light Dryden turbulence, d_s = 50 m, d_f = 300 m, six landing points evenly spaced on a
100 m circle about the area centre, aerodynamic dispersion 3 sigma = 5 %, guidance at
0.1 Hz and NMPC at 1 Hz.
"""

from __future__ import annotations

import csv
from importlib import resources

__all__ = ["BUILTIN_NAMES", "builtin_raw"]


def _table1_rows() -> list[dict]:
    text = resources.files("paraswarm.scenario").joinpath("data/paper_table1.csv").read_text()
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    return list(csv.DictReader(lines))


def _paper() -> dict:
    parafoils = []
    for row in _table1_rows():
        f = {k: float(v) for k, v in row.items() if k != "id"}
        parafoils.append({
            "label": f"parafoil {row['id']}",
            "position": [f["x"], f["y"], f["h"]],
            "attitude_deg": [f["phi_deg"], f["theta_deg"], f["psi_deg"]],
            "velocity_body": [f["u"], f["v"], f["w"]],
            "rates_deg": [f["p_deg"], f["q_deg"], f["r_deg"]],
        })
    return {
        "name": "paper",
        "seed": 1,
        "wind": {"speed": 3.0, "turbulence": "light"},
        "landing": {
            "center": [0.0, 0.0],
            "area_radius": 300.0,
            "safety_distance": 50.0,
            "altitude": 0.0,
            "heading_deg": 180.0,
            "points": {"circle_radius": 100.0, "start_deg": 0.0},
        },
        "vehicle": {"aero_dispersion": 0.05, "trim_brake": 0.25, "turn_fraction": 0.8},
        "rates": {"guidance_hz": 0.1, "control_hz": 1.0},
        "parafoil": parafoils,
    }


_BUILTINS = {"paper": _paper}
BUILTIN_NAMES: tuple[str, ...] = tuple(_BUILTINS)


def builtin_raw(name: str) -> dict:
    """The raw table of a built-in scenario (a fresh copy)."""
    return _BUILTINS[name]()
