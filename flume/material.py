"""The granular material of an experiment: bed grains, intruder and fluid, in SI units.

One frozen, validated description shared by the flow numbers (:func:`flume.hydraulics.flow_numbers`)
and the models (:mod:`model`), instead of the same five keywords passed around loose.

>>> m = Material(d_s_m=2e-3, d_l_m=5e-3, rho_p=2500.0, rho_f=1000.0, phi_max=0.61)
>>> m.size_ratio
2.5
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from flume.config import Experiment

__all__ = ["Material"]


def _field(doc: str, unit: str, default: Any = dataclasses.MISSING) -> Any:
    return field(default=default, metadata={"doc": doc, "unit": unit})


@dataclass(frozen=True)
class Material:
    """Bed grains, intruder and fluid of one experiment (SI).

    The bed grains and the intruder share one density ``rho_p`` (the thesis' bedload
    configuration, II.1.4). Build it from an experiment file with :meth:`from_experiment`.

    Raises
    ------
    ValueError
        A value that is not a finite number > 0, ``phi_max`` not below 1, or grains not denser than
        the fluid (the Shields number, the settling velocity and the lift closures all assume
        heavy grains).
    """

    d_s_m: float = _field("bed grain diameter d_s", "m")
    d_l_m: float = _field("intruder diameter d_l", "m")
    rho_p: float = _field("grain density rho_p (bed grains and intruder)", "kg/m^3")
    rho_f: float = _field("fluid density rho_f", "kg/m^3")
    phi_max: float = _field("volume fraction of the bed Phi_max (II.8)", "1")
    nu: float = _field("kinematic viscosity of the fluid", "m^2/s", 1.0e-6)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            if not (ok and v > 0):
                raise ValueError(
                    f"Material: {f.name} = {v!r} {f.metadata['unit']}; expected a finite number > 0 "
                    "(SI units)"
                )
        if not self.phi_max < 1:
            raise ValueError(
                f"Material: phi_max = {self.phi_max!r}; expected a volume fraction < 1"
            )
        if not self.rho_p > self.rho_f:
            raise ValueError(
                f"Material: rho_p = {self.rho_p} kg/m^3 must exceed rho_f = {self.rho_f} kg/m^3 "
                "(bedload: the Shields and settling formulas and the lift closures need grains "
                "denser than the fluid)"
            )

    @classmethod
    def from_experiment(cls, exp: Experiment) -> Material:
        """The ``[grains]`` and ``[fluid]`` tables of an experiment, in SI."""
        g, f = exp.grains, exp.fluid
        return cls(
            d_s_m=g.d_s_m, d_l_m=g.d_l_m, rho_p=g.rho_p, rho_f=f.rho_f, phi_max=g.phi_max, nu=f.nu
        )

    @property
    def size_ratio(self) -> float:
        """r = d_l / d_s [1]."""
        return self.d_l_m / self.d_s_m

    @property
    def pressure_gradient(self) -> float:
        """-dp~/dz~ = Phi_max (rho_p - rho_f) / rho_p [1]: the granular pressure gradient in units
        of rho_p g (II.8, IV.7)."""
        return self.phi_max * (self.rho_p - self.rho_f) / self.rho_p

    def to_dict(self) -> dict[str, float]:
        """Plain dict of the fields (JSON-ready)."""
        return dataclasses.asdict(self)

    @classmethod
    def describe(cls) -> list[tuple[str, str, str]]:
        """(name, unit, doc) of every field."""
        return [(f.name, f.metadata["unit"], f.metadata["doc"]) for f in dataclasses.fields(cls)]
