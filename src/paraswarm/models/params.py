"""Parameters of the heavy parafoil-payload system.

The nominal values are those of the seed paper's reference [23] vehicle (Wei, Gao,
Shao, Wang, Aerosp. Sci. Technol. 2024), tabulated in ``docs/model.md``.
The seed paper perturbs every aerodynamic coefficient of each vehicle with a Gaussian
draw whose three standard deviations are 5 % of the nominal value (Section IV.A);
:meth:`ParafoilParams.dispersed` implements that.

A parameter set is flattened into one vector (:meth:`ParafoilParams.to_vector`) in the
fixed order :data:`PARAM_NAMES`; the symbolic 6-DOF model takes that vector as an input,
so one compiled CasADi function serves every vehicle of a swarm, nominal or dispersed.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import ClassVar

import numpy as np

__all__ = ["ParafoilParams", "PARAM_NAMES", "AERO_COEFFICIENTS"]


@dataclass(frozen=True)
class ParafoilParams:
    """Physical and aerodynamic parameters of one parafoil-payload system (SI units).

    Attributes
    ----------
    rho : float
        Air density, kg/m^3.
    g : float
        Gravitational acceleration, m/s^2.
    m : float
        Total system mass, kg.
    Jxx, Jyy, Jzz : float
        Principal moments of inertia of the rigid system about its mass centre, kg m^2.
    b, c, S_p : float
        Canopy span (m), mean chord (m) and reference area (m^2).
    S_s, C_Ds : float
        Payload reference area (m^2) and its drag coefficient.
    mu_deg : float
        Rigging angle, deg: rotation about body y from canopy to body axes.
    r_ax, r_ay, r_az : float
        Vector from the mass centre to the apparent-mass centre (canopy), body axes, m.
    ma_x, ma_y, ma_z : float
        Apparent masses in canopy axes (Lissaman-Brown), kg.
    Ja_x, Ja_y, Ja_z : float
        Apparent moments of inertia in canopy axes, kg m^2.
    C_D0 ... C_ndeltaa : float
        Aerodynamic coefficients (dimensionless, rates per rad); see
        ``docs/model.md`` for the force and moment build-up.
    am_air : float
        Model option, 1 or 0: the velocity in the apparent-mass terms of eq. 2 is the
        air-relative one (1, default) or the inertial ``v_B`` as eq. 2 is printed (0).
        The air-relative form solves eq. 2 for the air-relative rates and adds the
        frame term ``v_B' = v_a' - omega x C w`` (docs/model.md). Both are identical in
        still air. With wind, the printed form is not Galilean invariant: a sustained 5 m/s downdraft, well inside light turbulence at the
        paper's release altitudes, makes it tumble from Table 1's parafoil 4 state,
        while the air-relative form settles to the same trim as in still air
        (``tests/test_sixdof.py::test_apparent_mass_galilean_invariance``).
    """

    rho: float = 1.225
    g: float = 9.8
    m: float = 1555.0
    Jxx: float = 5660.0
    Jyy: float = 2560.0
    Jzz: float = 4520.0
    b: float = 14.3
    c: float = 5.8
    S_p: float = 100.0
    S_s: float = 20.0
    C_Ds: float = 0.4
    mu_deg: float = -12.0
    r_ax: float = 0.5
    r_ay: float = 0.0
    r_az: float = -12.0
    ma_x: float = 9.39
    ma_y: float = 18.75
    ma_z: float = 336.64
    Ja_x: float = 4720.0
    Ja_y: float = 440.0
    Ja_z: float = 180.0
    C_D0: float = 0.25
    C_Dalpha2: float = 0.12
    C_Ddeltas: float = 0.05
    C_Ybeta: float = 0.4
    C_L0: float = 0.091
    C_Lalpha: float = 0.9
    C_Ldeltas: float = 0.21
    C_m0: float = 0.35
    C_malpha: float = -0.72
    C_mq: float = -1.49
    C_lbeta: float = -0.036
    C_lp: float = -0.84
    C_lr: float = -0.082
    C_ldeltaa: float = -0.0035
    C_nbeta: float = -0.0015
    C_np: float = -0.082
    C_nr: float = -0.27
    C_ndeltaa: float = 0.0115
    am_air: float = 1.0

    #: Canopy thickness and arc height (m): geometry behind the apparent-mass values,
    #: kept for reference; not used by the equations of motion.
    canopy_thickness: ClassVar[float] = 0.87
    canopy_arc_height: ClassVar[float] = 2.16

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not np.isfinite(v):
                raise ValueError(f"parameter {f.name} must be finite, got {v!r}")
        for name in ("rho", "g", "m", "Jxx", "Jyy", "Jzz", "b", "c", "S_p"):
            if getattr(self, name) <= 0:
                raise ValueError(f"parameter {name} must be positive, got {getattr(self, name)!r}")

    # ------------------------------------------------------------------ vectors
    def to_vector(self) -> np.ndarray:
        """All parameters as one float vector in the order of :data:`PARAM_NAMES`."""
        return np.array([getattr(self, n) for n in PARAM_NAMES], dtype=float)

    @classmethod
    def from_vector(cls, vec: np.ndarray) -> "ParafoilParams":
        """Inverse of :meth:`to_vector`."""
        vec = np.asarray(vec, dtype=float).ravel()
        if vec.size != len(PARAM_NAMES):
            raise ValueError(f"expected {len(PARAM_NAMES)} parameters, got {vec.size}")
        return cls(**dict(zip(PARAM_NAMES, vec.tolist())))

    def as_dict(self) -> dict[str, float]:
        """Plain dictionary of all parameters."""
        return asdict(self)

    # --------------------------------------------------------------- dispersion
    def dispersed(self, rng: np.random.Generator, three_sigma_fraction: float = 0.05) -> "ParafoilParams":
        """A copy with every aerodynamic coefficient drawn from a Gaussian about its value.

        Each coefficient c of :data:`AERO_COEFFICIENTS` becomes ``c * (1 + s * xi)`` with
        ``xi ~ N(0, 1)`` and ``s = three_sigma_fraction / 3`` (seed paper, Sec. IV.A:
        "5 % of the mean value as three standard deviations").

        Parameters
        ----------
        rng : numpy.random.Generator
            Source of the draws; pass a seeded generator for a reproducible vehicle.
        three_sigma_fraction : float
            Three standard deviations as a fraction of each nominal value (0.05 = 5 %).
        """
        if not (0.0 <= three_sigma_fraction < 1.0):
            raise ValueError(
                f"three_sigma_fraction must lie in [0, 1), got {three_sigma_fraction!r}"
            )
        xi = rng.standard_normal(len(AERO_COEFFICIENTS))
        sigma = three_sigma_fraction / 3.0
        changes = {
            name: getattr(self, name) * (1.0 + sigma * x) for name, x in zip(AERO_COEFFICIENTS, xi)
        }
        return replace(self, **changes)


#: Order of the parameter vector consumed by the symbolic model.
PARAM_NAMES: tuple[str, ...] = tuple(f.name for f in fields(ParafoilParams))

#: The coefficients perturbed by the per-vehicle dispersion (canopy and payload aerodynamics).
AERO_COEFFICIENTS: tuple[str, ...] = (
    "C_Ds",
    "C_D0",
    "C_Dalpha2",
    "C_Ddeltas",
    "C_Ybeta",
    "C_L0",
    "C_Lalpha",
    "C_Ldeltas",
    "C_m0",
    "C_malpha",
    "C_mq",
    "C_lbeta",
    "C_lp",
    "C_lr",
    "C_ldeltaa",
    "C_nbeta",
    "C_np",
    "C_nr",
    "C_ndeltaa",
)
