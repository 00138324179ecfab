"""The closed loop: guidance at 0.1 Hz, NMPC at 1 Hz, the truth simulator throughout."""
