"""The unit system of sphgrid, declared once.

Every file and figure a user sees is in cgs.  Solvers may integrate in code
units with G = 1; :class:`CodeUnits` converts between the two.  Physical
constants are the ones the physics brief fixes (G = 6.674e-8, M_sun = 1.989e33 g).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Gravitational constant [cm^3 g^-1 s^-2].
G = 6.674e-8
#: Solar mass [g].
M_SUN = 1.989e33
#: Astronomical unit [cm] (for labels only).
AU = 1.495978707e13
#: Seconds per year (Julian).
YEAR = 3.15576e7


@dataclass(frozen=True)
class CodeUnits:
    """Code units with G = 1 built from a length and a mass unit (both cgs).

    The time unit follows from G = 1: ``time = sqrt(length^3 / (G mass))`` [s].
    """

    length: float  # cm
    mass: float  # g

    @property
    def time(self) -> float:
        """Time unit [s]."""
        return math.sqrt(self.length**3 / (G * self.mass))

    @property
    def velocity(self) -> float:
        """Velocity unit [cm/s]."""
        return self.length / self.time

    @property
    def density(self) -> float:
        """Density unit [g/cm^3]."""
        return self.mass / self.length**3

    @property
    def acceleration(self) -> float:
        """Acceleration unit [cm/s^2]."""
        return self.length / self.time**2

    @property
    def energy(self) -> float:
        """Energy unit [erg]."""
        return self.mass * self.velocity**2

    @property
    def angular_momentum(self) -> float:
        """Angular momentum unit [g cm^2/s]."""
        return self.mass * self.length * self.velocity

    def as_dict(self) -> dict[str, float]:
        """The units in cgs, for file attributes."""
        return {
            "unit_length_cm": self.length,
            "unit_mass_g": self.mass,
            "unit_time_s": self.time,
            "unit_velocity_cm_per_s": self.velocity,
            "unit_density_g_per_cm3": self.density,
        }
