"""The truth simulator (the "real world" of every closed loop)."""

from .simulator import SimConfig, SimLog, TruthSimulator

__all__ = ["SimConfig", "SimLog", "TruthSimulator"]
