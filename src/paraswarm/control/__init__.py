"""Control layer: NMPC tracking on the 6-DOF model (eq. 27-31) and the moving-horizon
correction of the kinematic model (eq. 26)."""
