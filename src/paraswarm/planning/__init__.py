"""Guidance planning: landing OCP (eq. 11), sensitivity pricing (eq. 12-17), allocation (eq. 18-21)."""
