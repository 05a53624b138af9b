"""INFANTE hydrodynamic and rigid-body parameters (one frozen dataclass).

The paper (Vadapalli & Mahapatra 2023, Sections 2 and 5) takes the INFANTE
coefficients from its references [42, 43] without printing them.  What it does
print pins them down:

* Tables 2 and 3 give the +-10 % ranges of the four added-mass coefficients,
  whose mid-points are Zẇ = -4617.5 kg, Mq̇ = -1692.4 kg m², Yv̇ = -1715.4 kg and
  Nṙ = -1692.4 kg m² (exact: the printed ranges are symmetric to the digit).
* Section 5 prints the nominal Jacobians H_T, G_T of both planes at u = 2 m/s
  and [w, q, θ] = [v, r] = 0.1 and the four polytope vertices of each plane.
  The ratios between nominal and vertex rows fix the rigid-body mass and the
  two inertias; the rows themselves then fix every remaining coefficient.

The values below come from ``python -m study.paper.identify``: a nonlinear least
squares fit of the 17 free coefficients to the 70 non-structural printed
entries of Section 5 (H_T and G_T of both planes, nominal and four vertices
each), computed through the library's own AutoDiff linearization, with the
added-mass coefficients held at their Table 2/3 mid-points.  Fit residual:
max 6.4e-5, RMS 2.3e-5 over the 70 entries; with the values rounded as below,
max 5.3e-5 -- within the rounding of the paper's four printed decimals.
The rounding alone implies 1-sigma uncertainties of about 0.7 kg on the mass,
1.5 kg m² on Iz, 0.9 N on W - B and below 0.7 (units of the field) on every
hydrodynamic coefficient (``python -m study.paper.identify`` prints them).  The
fitted mass, 2234.8 ± 0.7 kg, is close to the 2234.5 kg usually quoted for
INFANTE.

Not identifiable: in the horizontal plane (eqs. 14, 15) only the combinations
``Y_v u + 2 Y_v|v| |v|`` (and likewise for r, N) at v = r = 0.1 appear in the
printed Jacobian, so the linear and |·|-quadratic damping cannot be separated.
We attribute all of it to the linear coefficients (quadratic ones zero), which
invents no number and keeps the linearization independent of the operating
point, as in the vertical plane. :func:`split_quadratic_damping` moves any
fraction into the quadratic terms while preserving the printed Jacobian.

Similarly W - B enters only through ``-(W - B) sin θ / (m - Zẇ)``, printed as
-0.0003 / -0.0004, so it is known to about 10 % only (22.4 N to 24.0 N).

Surge (eqs. 4, 13) is not modelled: Assumption 1 holds u constant.

Units are SI; forces in N, moments in N m, angles in rad.  Hydrodynamic
coefficients follow the paper's dimensional form, e.g. the heave force of the
stern plane is ``Z_δs u² δs`` so ``Z_δs`` is in kg/m.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

__all__ = [
    "InfanteParameters",
    "INFANTE_RIGID_BODY",
    "RIGID_BODY_FACTOR_RANGE",
    "IDENTIFICATION_ASSUMPTIONS",
    "HYDRODYNAMIC_COEFFICIENTS",
    "split_quadratic_damping",
]

#: Names of the hydrodynamic coefficients (the ones Monte Carlo perturbs).
HYDRODYNAMIC_COEFFICIENTS = (
    "Zwdot", "Mqdot", "Zw", "Zq", "Zds", "Mw", "Mq", "Mds",
    "Yvdot", "Nrdot", "Yv", "Yr", "Yvv", "Yrr", "Yds", "Nv", "Nr", "Nvv", "Nrr", "Nds",
)

#: What the identification had to choose (feeds the report's assumptions table).
IDENTIFICATION_ASSUMPTIONS = (
    {"item": "INFANTE coefficients (refs. [42, 43])",
     "paper": "not printed",
     "ours": "identified by least squares from the 70 printed entries of Section 5 (python -m study.paper.identify)",
     "reason": "the printed nominal and vertex matrices determine every coefficient that enters the "
               "linearization; residual below the printed precision"},
    {"item": "linear vs |·| quadratic damping, eqs. (14)-(15)",
     "paper": "both terms present, coefficients not printed",
     "ours": "all damping in the linear terms (Y_v|v|, Y_r|r|, N_v|v|, N_r|r| = 0)",
     "reason": "at v = r = 0.1 the Jacobian only fixes Y_v u + 2 Y_v|v| |v|; any split reproduces the "
               "printed matrices, so none is invented (split_quadratic_damping offers others)"},
    {"item": "W - B",
     "paper": "not printed; enters H_T[0, 2] = -0.0003 (vertices -0.0003 / -0.0004)",
     "ours": "23.35 N (heavy), known only to about ±4 %",
     "reason": "the only printed trace of the net weight is a one-digit entry"},
    {"item": "operating point of Section 5",
     "paper": "called an equilibrium: [w, q, θ] = [0.1, 0.1, 0.1], [v, r] = [0.1, 0.1]",
     "ours": "used as a linearization point that is not an equilibrium (FirstOrderTaylorApproximation)",
     "reason": "the derivatives are not zero there; the Jacobian, not an equilibrium, is what eq. (19) needs"},
)

#: Fields that must be strictly positive (rigid-body quantities).
_POSITIVE = ("mass", "Iy", "Iz", "gravity")
#: Added-mass coefficients are negative for a body in water (they add inertia).
_NEGATIVE = ("Zwdot", "Mqdot", "Yvdot", "Nrdot")

#: INFANTE's identified rigid-body values (module docstring): mass [kg], Iy and Iz [kg m^2].
INFANTE_RIGID_BODY = {"mass": 2234.8, "Iy": 1700.4, "Iz": 2506.4}
#: Accepted range of the mass and the two inertias, as factors of INFANTE's [-]: 0.1x to 10x.  The
#: hydrodynamic coefficients were identified for INFANTE (a 4.5 m, 2.2 t vehicle); a mass or inertia an
#: order of magnitude away is another vehicle, to which they do not apply (and a vanishing inertia
#: makes eqs. (8)-(9), (17)-(18) stiff enough to stall the integrator).
RIGID_BODY_FACTOR_RANGE = (0.1, 10.0)
#: The divisions of the plant: (label, rigid-body field, added-mass field, equation) (eqs. 8-9, 17-18).
_EFFECTIVE_INERTIAS = (
    ("mass - Zwdot", "mass", "Zwdot", "eq. (8) divides ẇ by it"),
    ("Iy - Mqdot", "Iy", "Mqdot", "eq. (9) divides q̇ by it"),
    ("mass - Yvdot", "mass", "Yvdot", "eq. (17) divides v̇ by it"),
    ("Iz - Nrdot", "Iz", "Nrdot", "eq. (18) divides ṙ by it"),
)


def _describe(value) -> str:
    """A parameter value for a message: a number, or an array's size and range (never its full repr)."""
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        return f"{float(array)!r}"
    if array.size == 0:
        return "an empty array"
    return f"an array of {array.size} values in [{array.min():.6g}, {array.max():.6g}]"


def _meta(unit: str, source: str) -> dict:
    return {"unit": unit, "source": source}


_ID = "identified by study.paper.identify from the Section 5 matrices"


@dataclass(frozen=True)
class InfanteParameters:
    """INFANTE coefficients at constant surge (paper eqs. 1-18).

    Every field carries ``metadata["unit"]`` and ``metadata["source"]``.
    Values may be floats or, for batch (Monte Carlo) use, equal-length numpy
    arrays; every value is validated on construction.

    Raises
    ------
    ValueError
        If a field is non-finite, a rigid-body quantity is not positive, the
        mass or an inertia is outside :data:`RIGID_BODY_FACTOR_RANGE` times
        INFANTE's (:data:`INFANTE_RIGID_BODY`), an added-mass coefficient is
        not negative, or an effective inertia (m - Zẇ, Iy - Mq̇, m - Yv̇,
        Iz - Nṙ, the divisors of eqs. 8-9, 17-18) is not positive.  The message
        names the field, its value (an array by its range) and the limit.
    """

    # Rigid body.
    mass: float = field(default=INFANTE_RIGID_BODY["mass"], metadata=_meta("kg", _ID))
    Iy: float = field(default=INFANTE_RIGID_BODY["Iy"], metadata=_meta("kg m^2", _ID))
    Iz: float = field(default=INFANTE_RIGID_BODY["Iz"], metadata=_meta("kg m^2", _ID))
    gravity: float = field(default=9.81, metadata=_meta("m/s^2", "standard"))
    weight_minus_buoyancy: float = field(default=23.35, metadata=_meta("N", _ID + " (+-4 %)"))
    #: z_B B of eq. (6) (z_B < 0: buoyancy centre above the CG, NED).
    zB_buoyancy: float = field(default=-897.93, metadata=_meta("N m", _ID))
    # Vertical plane (eqs. 5, 6, 8, 9).
    Zwdot: float = field(default=-4617.5, metadata=_meta("kg", "Table 2 mid-point"))
    Mqdot: float = field(default=-1692.4, metadata=_meta("kg m^2", "Table 2 mid-point"))
    Zw: float = field(default=-3001.66, metadata=_meta("kg/m", _ID))
    Zq: float = field(default=2618.52, metadata=_meta("kg", _ID))
    Zds: float = field(default=-689.87, metadata=_meta("kg/m", _ID))
    Mw: float = field(default=2112.07, metadata=_meta("kg", _ID))
    Mq: float = field(default=-6304.59, metadata=_meta("kg m", _ID))
    Mds: float = field(default=-791.47, metadata=_meta("kg", _ID))
    # Horizontal plane (eqs. 14, 15, 17, 18).
    Yvdot: float = field(default=-1715.4, metadata=_meta("kg", "Table 3 mid-point"))
    Nrdot: float = field(default=-1692.4, metadata=_meta("kg m^2", "Table 3 mid-point"))
    Yv: float = field(default=-413.59, metadata=_meta("kg/m", _ID))
    Yr: float = field(default=432.76, metadata=_meta("kg", _ID))
    Yvv: float = field(default=0.0, metadata=_meta("kg/m", "not identifiable; zero (module docstring)"))
    Yrr: float = field(default=0.0, metadata=_meta("kg m", "not identifiable; zero (module docstring)"))
    Yds: float = field(default=117.24, metadata=_meta("kg/m", _ID))
    Nv: float = field(default=-805.58, metadata=_meta("kg", _ID))
    Nr: float = field(default=-1788.30, metadata=_meta("kg m", _ID))
    Nvv: float = field(default=0.0, metadata=_meta("kg", "not identifiable; zero (module docstring)"))
    Nrr: float = field(default=0.0, metadata=_meta("kg m^2", "not identifiable; zero (module docstring)"))
    Nds: float = field(default=-333.54, metadata=_meta("kg", _ID))

    def __post_init__(self):
        for f in dataclasses.fields(self):
            raw = getattr(self, f.name)
            kind = np.asarray(raw).dtype.kind if not isinstance(raw, (str, bytes)) else "U"
            if isinstance(raw, (bool, np.bool_)) or kind not in "iuf":
                raise ValueError(f"InfanteParameters.{f.name} must be a real number (or an array of them, "
                                 f"{self.unit(f.name)}), got {raw!r}")
            value = np.asarray(raw, dtype=float)
            if not np.all(np.isfinite(value)):
                raise ValueError(f"InfanteParameters.{f.name} must be finite, got {_describe(raw)}")
        for name in _POSITIVE:
            if not np.all(np.asarray(getattr(self, name)) > 0):
                raise ValueError(
                    f"InfanteParameters.{name} must be > 0 ({self.unit(name)}), got {_describe(getattr(self, name))}")
        low, high = RIGID_BODY_FACTOR_RANGE
        for name, nominal in INFANTE_RIGID_BODY.items():
            value = np.asarray(getattr(self, name), dtype=float)
            if not np.all((value >= low * nominal) & (value <= high * nominal)):
                raise ValueError(
                    f"InfanteParameters.{name} = {_describe(value)} {self.unit(name)} out of range: must be in "
                    f"[{low * nominal:g}, {high * nominal:g}] {self.unit(name)} ({low:g}x to {high:g}x INFANTE's "
                    f"{nominal:g}, RIGID_BODY_FACTOR_RANGE): beyond it is another vehicle, to which the identified "
                    f"coefficients do not apply")
        for name in _NEGATIVE:
            if not np.all(np.asarray(getattr(self, name)) < 0):
                raise ValueError(
                    f"InfanteParameters.{name} (added mass) must be < 0 ({self.unit(name)}), "
                    f"got {_describe(getattr(self, name))}")
        for label, rigid, added, reason in _EFFECTIVE_INERTIAS:
            value = np.asarray(getattr(self, rigid), dtype=float) - np.asarray(getattr(self, added), dtype=float)
            if not np.all(value > 0):
                raise ValueError(f"InfanteParameters: effective inertia {label} = {_describe(value)} must be > 0: "
                                 f"{reason}")

    # ------------------------------------------------------------------
    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """All field names, in declaration order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def unit(cls, name: str) -> str:
        """Unit of field ``name``."""
        return {f.name: f.metadata.get("unit", "") for f in dataclasses.fields(cls)}[name]

    def scaled(self, factors: Mapping[str, float] | None = None, **kwargs: float) -> "InfanteParameters":
        """Return a copy with named fields multiplied by the given factors.

        Parameters
        ----------
        factors, **kwargs
            ``{field: factor}``; e.g. ``p.scaled(Zwdot=1.1, Mqdot=0.9)``.
            Factors may be arrays (batch of draws).

        Raises
        ------
        KeyError
            For a name that is not a field (the message lists the valid ones).
        ValueError
            For a non-finite factor, or if the result is non-physical.
        """
        merged = dict(factors or {}, **kwargs)
        names = set(self.field_names())
        unknown = sorted(set(merged) - names)
        if unknown:
            raise KeyError(
                f"unknown InfanteParameters field(s) {unknown}; valid fields: {sorted(names)}")
        changes = {}
        for name, factor in merged.items():
            factor_array = np.asarray(factor, dtype=float)
            if not np.all(np.isfinite(factor_array)):
                raise ValueError(f"scale factor for InfanteParameters.{name} must be finite, got {factor!r}")
            changes[name] = getattr(self, name) * (factor if factor_array.ndim else float(factor))
        return dataclasses.replace(self, **changes)

    def replaced(self, **values: float) -> "InfanteParameters":
        """Return a copy with fields set to new values (validated, unknown names rejected)."""
        unknown = sorted(set(values) - set(self.field_names()))
        if unknown:
            raise KeyError(
                f"unknown InfanteParameters field(s) {unknown}; valid fields: {sorted(self.field_names())}")
        return dataclasses.replace(self, **values)

    def as_dict(self) -> dict[str, float]:
        """Field values as plain floats (scalar parameters only)."""
        return {name: float(getattr(self, name)) for name in self.field_names()}


def split_quadratic_damping(parameters: InfanteParameters, fraction: float,
                            speed: float = 2.0, v0: float = 0.1, r0: float = 0.1) -> InfanteParameters:
    """Move a fraction of the horizontal damping into the |·| terms of eqs. (14)-(15).

    The Jacobian of ``Y_v u v + Y_v|v| v|v|`` at ``v0`` is ``Y_v u + 2 Y_v|v| |v0|``;
    this keeps that sum (and the r, N analogues) fixed, so the printed Section 5.1
    linearization is reproduced for any ``fraction`` in [0, 1].
    """
    if not 0.0 <= fraction <= 1.0 or not math.isfinite(fraction):
        raise ValueError(f"fraction must be in [0, 1], got {fraction!r}")
    p = parameters
    total = {
        "Yv": p.Yv * speed + 2 * p.Yvv * abs(v0), "Nv": p.Nv * speed + 2 * p.Nvv * abs(v0),
        "Yr": (p.Yr) * speed + 2 * p.Yrr * abs(r0), "Nr": p.Nr * speed + 2 * p.Nrr * abs(r0),
    }
    return p.replaced(
        Yv=(1 - fraction) * total["Yv"] / speed, Yvv=fraction * total["Yv"] / (2 * abs(v0)),
        Nv=(1 - fraction) * total["Nv"] / speed, Nvv=fraction * total["Nv"] / (2 * abs(v0)),
        Yr=(1 - fraction) * total["Yr"] / speed, Yrr=fraction * total["Yr"] / (2 * abs(r0)),
        Nr=(1 - fraction) * total["Nr"] / speed, Nrr=fraction * total["Nr"] / (2 * abs(r0)),
    )
