"""Multirotor geometry and allocation effectiveness (Sec. 4.1, Table 1, for any layout).

Component positions are given in the structural frame (ST aft, BL right, WL up, origin on
the frame's top surface) and used in body FRD axes relative to the CG:
p_body = [-(ST - ST_cg), BL - BL_cg, -(WL - WL_cg)]. The rotors come from
:class:`~slungload.params.RotorParams`: a preset layout (arms on a circle about the
structural origin, spin alternating, optionally canted or coaxial; the paper's vehicle is
``"octa-x"``: eight rotors in one plane) or an explicit list of hubs (body FRD relative to
the CG), spins and thrust axes. Every array here has one row per rotor: the rotor count
follows the data.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slungload.params import (
    LAYOUTS,
    CableParams,
    ParameterError,
    PropellerParams,
    RotorParams,
    VehicleParams,
)

__all__ = [
    "MultirotorGeometry",
    "structural_to_body",
    "multirotor_geometry",
    "effectiveness_matrix",
    "rotor_frame",
]

_FLAT = np.array([0.0, 0.0, -1.0])


def structural_to_body(st_m: float, bl_m: float, wl_m: float, vehicle: VehicleParams):
    """Body FRD position (m) relative to the CG of a point given in the structural frame."""
    return np.array([-(st_m - vehicle.cg_st_m), bl_m - vehicle.cg_bl_m, -(wl_m - vehicle.cg_wl_m)])


@dataclass(frozen=True)
class MultirotorGeometry:
    """Where things are on one multirotor, body FRD relative to the CG, m.

    Attributes
    ----------
    rotor_positions_b : (n, 3) hub positions
    spin : (n,) +1 counter-clockwise seen from above (angular velocity along -axis), -1 not
    rotor_axes_b : (n, 3) unit thrust directions ((0, 0, -1) for a flat rotor)
    hook_b, centre_of_pressure_b, computer_b : (3,) positions
    """

    rotor_positions_b: np.ndarray
    spin: np.ndarray
    rotor_axes_b: np.ndarray
    hook_b: np.ndarray
    centre_of_pressure_b: np.ndarray
    computer_b: np.ndarray

    @property
    def n_rotors(self) -> int:
        return len(self.spin)

    @property
    def canted(self) -> np.ndarray:
        """(n,) True where a rotor's thrust axis is not body -z."""
        return np.any(self.rotor_axes_b != _FLAT, axis=1)


def rotor_frame(axis_b: np.ndarray) -> np.ndarray:
    """R (3x3) from a rotor's hub frame (its -z along the thrust axis) to body FRD: the
    smallest rotation taking (0, 0, -1) to ``axis_b``."""
    a = np.asarray(axis_b, float)
    k = np.cross(_FLAT, a)
    s, c = np.linalg.norm(k), float(_FLAT @ a)
    if s < 1e-15:
        return np.eye(3)
    k = k / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * kx + (1 - c) * kx @ kx


def _preset_rotors(rotor: RotorParams, propeller: PropellerParams, vehicle: VehicleParams):
    arms, _, coax = LAYOUTS[rotor.layout]
    gap = 2 * rotor.layout_radius_m * np.sin(np.pi / arms)
    if not gap > 2 * propeller.radius_m:
        raise ParameterError(
            f"RotorParams.layout_radius_m = {rotor.layout_radius_m!r}: propellers of radius "
            f"{propeller.radius_m:g} m overlap (neighbouring hubs {gap:.3f} m apart); need "
            f"layout_radius_m > {propeller.radius_m / np.sin(np.pi / arms):.4f} m"
        )
    az = np.radians(rotor.first_azimuth_deg + (360.0 / arms) * np.arange(arms))
    # a circle about the structural origin's vertical, azimuth from the nose to the right
    circle = np.stack([rotor.layout_radius_m * np.cos(az), rotor.layout_radius_m * np.sin(az),
                       np.zeros(arms)], axis=1)  # fmt: skip
    spin = rotor.first_spin * (-1.0) ** np.arange(arms)
    levels = [(rotor.plane_wl_m, 1.0)]
    if coax:
        half = rotor.coax_spacing_m / 2
        levels = [(rotor.plane_wl_m + half, 1.0), (rotor.plane_wl_m - half, -1.0)]
    hubs, spins, axes = [], [], []
    for wl, sign in levels:
        hubs.append(circle + structural_to_body(0.0, 0.0, wl, vehicle))
        spins.append(sign * spin)
        axes.append(np.tile(_FLAT, (arms, 1)))
    hubs, spins, axes = np.vstack(hubs), np.concatenate(spins), np.vstack(axes)
    if rotor.cant_deg != 0.0:
        az_all = np.tile(az, len(levels))
        for j in range(len(spins)):
            radial = np.array([np.cos(az_all[j]), np.sin(az_all[j]), 0.0])
            angle = np.radians(spins[j] * rotor.cant_deg)
            # tilt about the arm: -z turned towards the reaction direction of the spin
            tangent = np.cross(radial, _FLAT)  # p x tangent along +z_b
            axes[j] = _FLAT * np.cos(angle) + tangent * np.sin(angle)
    return hubs, spins, axes


def multirotor_geometry(
    vehicle: VehicleParams, rotor: RotorParams, propeller: PropellerParams, cable: CableParams
) -> MultirotorGeometry:
    """The layout of ``rotor`` (see the module docstring); raises ParameterError if a
    preset's propellers overlap."""
    if rotor.layout == "explicit":
        hubs = np.array([r.position_b_m for r in rotor.rotors], float)
        spins = np.array([float(r.spin) for r in rotor.rotors])
        axes = np.array([r.axis_b for r in rotor.rotors], float)
    else:
        hubs, spins, axes = _preset_rotors(rotor, propeller, vehicle)
    return MultirotorGeometry(
        rotor_positions_b=hubs,
        spin=spins,
        rotor_axes_b=axes,
        hook_b=structural_to_body(cable.hook_st_m, cable.hook_bl_m, cable.hook_wl_m, vehicle),
        centre_of_pressure_b=structural_to_body(vehicle.cp_st_m, vehicle.cp_bl_m,
                                                vehicle.cp_wl_m, vehicle),  # fmt: skip
        computer_b=structural_to_body(vehicle.computer_st_m, vehicle.computer_bl_m,
                                      vehicle.computer_wl_m, vehicle),  # fmt: skip
    )


def effectiveness_matrix(geometry: MultirotorGeometry, k_thrust: float, k_torque: float):
    """E (4 x n): [T (N, collective thrust along -z_b); tau_b (N m)] = E Omega^2 for rotor
    thrust k_T Omega^2 along each rotor's axis a_j and drag torque k_Q Omega^2 (hover
    coefficients): column j = [k_T (-a_jz); k_T (p_j x a_j) - spin_j k_Q a_j]."""
    p, a = geometry.rotor_positions_b, geometry.rotor_axes_b
    if not geometry.canted.any():
        return np.vstack([
            np.full(geometry.n_rotors, k_thrust),
            -p[:, 1] * k_thrust,  # roll: p x (0, 0, -T)
            p[:, 0] * k_thrust,  # pitch
            geometry.spin * k_torque,  # yaw: reaction of the rotor drag torque
        ])  # fmt: skip
    moment = np.cross(p, a) * k_thrust - (geometry.spin * k_torque)[:, None] * a
    return np.vstack([-a[:, 2] * k_thrust, moment.T])
