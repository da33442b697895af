"""The quadrotor and its scene as MJCF written from primitive geoms (no downloaded assets).

The vehicle is a 320 mm-class X-frame quadrotor (motor-to-motor diagonal 0.32 m; the mass of menagerie's Skydio X2):
1.2 kg in all, rotor axes 0.16 m from the centre, four thrust actuators at sites ``thrust0..3`` whose gear adds the
rotor's yaw reaction torque (``gear="0 0 1 0 0 ±k"``, sign alternating with the spin direction), 0–7.5 N each
(thrust-to-weight 2.5). Inertia comes from the geoms' masses and shapes, as MuJoCo computes it. One box covers the
frame for contacts; arms, rotors and battery are visual-only mass.

One scene holds ``worlds`` independent copies of a task (each ``n`` vehicles, a lattice of waypoint markers and a
ground target drawn as a mocap disc) laid out ``world_gap`` metres apart on one ground plane, so a single ``mj_step``
advances every world and vehicles of different worlds never touch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ROTOR_SIGNS = (1.0, -1.0, 1.0, -1.0)
"""Spin direction of rotors 0..3 (front-right, front-left, back-left, back-right): sign of the yaw reaction."""


@dataclass(frozen=True)
class Airframe:
    """Physical parameters of the vehicle."""

    arm: float = 0.16
    """rotor axis distance from the centre (m)"""
    body_mass: float = 0.80
    rotor_mass: float = 0.05
    battery_mass: float = 0.20
    max_thrust: float = 7.5
    """per rotor (N)"""
    yaw_coefficient: float = 0.0201
    """rotor reaction torque per newton of thrust (N·m/N), menagerie's X2 value"""
    collision_half: tuple[float, float, float] = (0.2, 0.2, 0.05)

    @property
    def mass(self) -> float:
        return self.body_mass + 4 * self.rotor_mass + self.battery_mass

    def rotor_positions(self) -> np.ndarray:
        """[4, 2] rotor (x, y) in the body frame, X configuration."""
        d = self.arm / np.sqrt(2.0)
        return np.array([[d, -d], [d, d], [-d, d], [-d, -d]])


def _vehicle(name: str, pos, frame: Airframe, color: str) -> str:
    rotors = frame.rotor_positions()
    cx, cy, cz = frame.collision_half
    parts = [
        f'<body name="{name}" pos="{pos[0]:.4f} {pos[1]:.4f} {pos[2]:.4f}">',
        "<freejoint/>",
        f'<geom name="{name}_hull" type="box" size="{cx} {cy} {cz}" mass="0" rgba="0 0 0 0" group="3"/>',
        f'<geom type="box" size="0.06 0.06 0.025" mass="{frame.body_mass}" rgba="{color}" contype="0" '
        'conaffinity="0"/>',
        f'<geom type="box" size="0.05 0.03 0.015" pos="0 0 -0.04" mass="{frame.battery_mass}" rgba=".2 .2 .2 1" '
        'contype="0" conaffinity="0"/>',
    ]
    for i, (x, y) in enumerate(rotors):
        parts += [
            f'<geom type="capsule" fromto="0 0 0 {x:.4f} {y:.4f} 0" size="0.008" mass="0" rgba=".3 .3 .3 1" '
            'contype="0" conaffinity="0"/>',
            f'<geom type="cylinder" pos="{x:.4f} {y:.4f} 0.02" size="0.06 0.004" mass="{frame.rotor_mass}" '
            f'rgba=".7 .7 .7 .6" contype="0" conaffinity="0"/>',
            f'<site name="{name}_thrust{i}" pos="{x:.4f} {y:.4f} 0.02"/>',
        ]
    parts.append("</body>")
    return "\n".join(parts)


def scene_xml(*, worlds: int, n: int, rows: int, cols: int, spacing: float, altitudes: list[float],
              timestep: float, frame: Airframe, world_gap: float, integrator: str = "Euler",
              motors: bool = True) -> str:
    """MJCF of ``worlds`` copies of an ``n``-vehicle task on a rows×cols waypoint lattice (``motors``: with the four
    thrust motors of every vehicle; without, thrust is applied by the caller as body wrenches)."""
    colors = ["0.15 0.45 0.95 1", "0.95 0.55 0.1 1", "0.2 0.75 0.3 1", "0.75 0.2 0.75 1"]
    bodies, markers, actuators = [], [], []
    for w in range(worlds):
        ox = w * world_gap
        for r in range(rows):
            for c in range(cols):
                markers.append(f'<site pos="{ox + c * spacing:.4f} {r * spacing:.4f} 0.005" type="cylinder" '
                               'size="0.08 0.005" rgba=".5 .5 .5 .5"/>')
        bodies.append(f'<body name="target_{w}" mocap="true" pos="{ox:.4f} 0 0.01">'
                      '<geom type="cylinder" size="0.25 0.01" rgba=".9 .2 .15 1" contype="0" conaffinity="0"/>'
                      "</body>")
        for i in range(n):
            name = f"w{w}_q{i}"
            bodies.append(_vehicle(name, (ox, 0.0, altitudes[i]), frame, colors[i % len(colors)]))
            for k, sign in enumerate(ROTOR_SIGNS if motors else ()):
                actuators.append(f'<motor site="{name}_thrust{k}" gear="0 0 1 0 0 {sign * frame.yaw_coefficient}" '
                                 f'ctrllimited="true" ctrlrange="0 {frame.max_thrust}"/>')
    return f"""<mujoco model="dectl_quadrotors">
<option timestep="{timestep}" integrator="{integrator}" density="0" viscosity="0"/>
<visual><global offwidth="640" offheight="480"/></visual>
<worldbody>
<light pos="0 0 20" dir="0 0 -1" directional="true"/>
<geom name="ground" type="plane" size="0 0 1" rgba=".85 .85 .8 1"/>
{chr(10).join(markers)}
{chr(10).join(bodies)}
</worldbody>
<actuator>
{chr(10).join(actuators)}
</actuator>
</mujoco>"""
