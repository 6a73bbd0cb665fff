"""Cabin geometry of the Volt Gen II test vehicle (Table 2.1) and physical constants.

Table 2.1 lists the shell (wall) area as 6.82 m^2, which equals roof 2.04 + front 1.0 +
right & left walls 1.88 + rear 1.19 + right & left windows 0.71: so the side entries are
the *sum* of both sides, and the windshields are counted separately. Those readings are
used here: each side wall is 0.94 m^2 and each side window 0.355 m^2.
"""

from __future__ import annotations

from dataclasses import dataclass

STEFAN_BOLTZMANN_W_M2_K4 = 5.670374419e-8
SOLAR_CONSTANT_W_M2 = 1367.0  # S_o of Eq. (B.5)
CP_AIR_J_KG_K = 1006.0
CP_COOLANT_J_KG_K = 3500.0  # 50/50 ethylene glycol-water near 60 degC
GASOLINE_LHV_J_KG = 43.42e6  # LHV 43,420 kJ/kg (§5.1 energy accounting)
KELVIN = 273.15


@dataclass(frozen=True)
class Surface:
    """One exterior surface of the cabin.

    Attributes
    ----------
    name : e.g. ``"front_windshield"``
    area_m2 : area [m^2]
    tilt_deg : tilt from horizontal [deg] (0 = roof, 90 = vertical wall)
    azimuth_offset_deg : outward normal azimuth relative to the vehicle heading [deg]
        (0 = forward, 90 = right, 180 = rear, 270 = left)
    glass : ``True`` for glazing (solar passes to the interior mass, Eq. (3.10))
    """

    name: str
    area_m2: float
    tilt_deg: float
    azimuth_offset_deg: float
    glass: bool


@dataclass(frozen=True)
class CabinGeometry:
    """Areas of the cabin nodes and its exterior surfaces (Table 2.1)."""

    shell_area_m2: float = 6.82
    interior_mass_area_m2: float = 8.31
    surfaces: tuple[Surface, ...] = (
        Surface("roof", 2.04, 0.0, 0.0, False),
        Surface("front_wall", 1.00, 90.0, 0.0, False),
        Surface("right_wall", 0.94, 90.0, 90.0, False),
        Surface("left_wall", 0.94, 90.0, 270.0, False),
        Surface("rear_wall", 1.19, 90.0, 180.0, False),
        Surface("front_windshield", 1.26, 26.94, 0.0, True),
        Surface("rear_windshield", 1.00, 16.37, 180.0, True),
        Surface("right_window", 0.355, 90.0, 90.0, True),
        Surface("left_window", 0.355, 90.0, 270.0, True),
    )

    @property
    def glass_area_m2(self) -> float:
        return sum(s.area_m2 for s in self.surfaces if s.glass)

    @property
    def opaque_area_m2(self) -> float:
        return sum(s.area_m2 for s in self.surfaces if not s.glass)


VOLT_GEN2_GEOMETRY = CabinGeometry()
