"""Wind: the known constant wind and Dryden turbulence (seed's w_c + w_d)."""

from .dryden import DrydenTurbulence, Intensity, intensities, scale_lengths, spectrum_u, spectrum_vw
from .field import WindField

__all__ = [
    "DrydenTurbulence",
    "Intensity",
    "WindField",
    "intensities",
    "scale_lengths",
    "spectrum_u",
    "spectrum_vw",
]
