"""Octarotor geometry and allocation effectiveness (Sec. 4.1, Table 1).

Component positions are given in the structural frame (ST aft, BL right, WL up, origin on
the frame's top surface) and used in body FRD axes relative to the CG:
p_body = [-(ST - ST_cg), BL - BL_cg, -(WL - WL_cg)]. Eight rotors lie in one plane on a
circle, spin alternating; each rotor's thrust points along body -z.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slungload.params import (
    CableParams,
    ParameterError,
    PropellerParams,
    RotorParams,
    VehicleParams,
)

__all__ = [
    "N_ROTORS",
    "OctarotorGeometry",
    "structural_to_body",
    "octarotor_geometry",
    "effectiveness_matrix",
]

N_ROTORS = 8


def structural_to_body(st_m: float, bl_m: float, wl_m: float, vehicle: VehicleParams):
    """Body FRD position (m) relative to the CG of a point given in the structural frame."""
    return np.array([-(st_m - vehicle.cg_st_m), bl_m - vehicle.cg_bl_m, -(wl_m - vehicle.cg_wl_m)])


@dataclass(frozen=True)
class OctarotorGeometry:
    """Where things are on one octarotor, body FRD relative to the CG, m.

    Attributes
    ----------
    rotor_positions_b : (8, 3) hub positions
    spin : (8,) +1 counter-clockwise seen from above (angular velocity along -z_b), -1 not
    hook_b, centre_of_pressure_b, computer_b : (3,) positions
    """

    rotor_positions_b: np.ndarray
    spin: np.ndarray
    hook_b: np.ndarray
    centre_of_pressure_b: np.ndarray
    computer_b: np.ndarray


def octarotor_geometry(
    vehicle: VehicleParams, rotor: RotorParams, propeller: PropellerParams, cable: CableParams
) -> OctarotorGeometry:
    """The octarotor layout of the module docstring; raises ParameterError if propellers
    overlap."""
    gap = 2 * rotor.layout_radius_m * np.sin(np.pi / N_ROTORS)
    if not gap > 2 * propeller.radius_m:
        raise ParameterError(
            f"RotorParams.layout_radius_m = {rotor.layout_radius_m!r}: propellers of radius "
            f"{propeller.radius_m:g} m overlap (neighbouring hubs {gap:.3f} m apart); need "
            f"layout_radius_m > {propeller.radius_m / np.sin(np.pi / N_ROTORS):.4f} m"
        )
    az = np.radians(rotor.first_azimuth_deg + 45.0 * np.arange(N_ROTORS))
    # a circle about the structural origin's vertical, azimuth from the nose to the right
    circle = np.stack([rotor.layout_radius_m * np.cos(az), rotor.layout_radius_m * np.sin(az),
                       np.zeros(N_ROTORS)], axis=1)  # fmt: skip
    hubs = circle + structural_to_body(0.0, 0.0, rotor.plane_wl_m, vehicle)
    spin = rotor.first_spin * (-1.0) ** np.arange(N_ROTORS)
    return OctarotorGeometry(
        rotor_positions_b=hubs,
        spin=spin,
        hook_b=structural_to_body(cable.hook_st_m, cable.hook_bl_m, cable.hook_wl_m, vehicle),
        centre_of_pressure_b=structural_to_body(vehicle.cp_st_m, vehicle.cp_bl_m,
                                                vehicle.cp_wl_m, vehicle),  # fmt: skip
        computer_b=structural_to_body(vehicle.computer_st_m, vehicle.computer_bl_m,
                                      vehicle.computer_wl_m, vehicle),  # fmt: skip
    )


def effectiveness_matrix(geometry: OctarotorGeometry, k_thrust: float, k_torque: float):
    """E (4x8): [T_total (N, up); tau_b (N m)] = E Omega^2 for thrust k_T Omega^2 along -z_b
    and torque k_Q Omega^2 per rotor (hover coefficients)."""
    p = geometry.rotor_positions_b
    return np.vstack([
        np.full(N_ROTORS, k_thrust),
        -p[:, 1] * k_thrust,  # roll: p x (0, 0, -T)
        p[:, 0] * k_thrust,  # pitch
        geometry.spin * k_torque,  # yaw: reaction of the rotor drag torque
    ])  # fmt: skip
