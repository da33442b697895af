"""Cascaded low-level control at the physics rate, vectorised over every vehicle of every world.

position error → saturated velocity command → acceleration command (tilt-limited) → thrust vector; the thrust
vector's direction with zero yaw is the desired attitude, tracked by a geometric SO(3) attitude controller (Lee et
al. 2010) whose body torques and collective thrust are mixed into the four rotor thrusts and clipped to the rotors'
range. Every array is [V, ...] over V vehicles. The controller runs at every physics step, so its cost per call is
kept to a few dozen array operations: bilinear maps (rotation from quaternion, attitude error, gyroscopic term) are
one outer product and one matrix product each.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GRAVITY = 9.81


@dataclass(frozen=True)
class Gains:
    position: float = 1.8
    """velocity command per metre of position error (1/s)"""
    velocity: float = 4.0
    """acceleration command per m/s of velocity error (1/s)"""
    attitude: float = 250.0
    """angular acceleration per radian of attitude error (1/s²)"""
    rate: float = 28.0
    """angular acceleration per rad/s of body rate (1/s)"""
    max_speed: float = 2.0
    """horizontal speed limit (m/s)"""
    max_climb: float = 1.5
    """vertical speed limit (m/s)"""
    max_tilt: float = 0.45
    """commanded tilt limit (rad)"""


def _quat_matrix_map() -> np.ndarray:
    """[16, 9]: vec(q ⊗ q) @ map = vec(R(q)) for a unit quaternion q = (w, x, y, z), R row-major."""
    w, x, y, z = range(4)
    terms = {  # R = I + 2 [[-(yy+zz), xy-wz, xz+wy], [xy+wz, -(xx+zz), yz-wx], [xz-wy, yz+wx, -(xx+yy)]]
        0: [(1, w, w), (1, x, x), (-1, y, y), (-1, z, z)],
        1: [(2, x, y), (-2, w, z)], 2: [(2, x, z), (2, w, y)],
        3: [(2, x, y), (2, w, z)], 4: [(1, w, w), (-1, x, x), (1, y, y), (-1, z, z)],
        5: [(2, y, z), (-2, w, x)], 6: [(2, x, z), (-2, w, y)], 7: [(2, y, z), (2, w, x)],
        8: [(1, w, w), (-1, x, x), (-1, y, y), (1, z, z)],
    }
    out = np.zeros((16, 9))
    for entry, products in terms.items():
        for coefficient, a, b in products:
            out[a * 4 + b, entry] += coefficient
    return out


def _attitude_error_map() -> np.ndarray:
    """[81, 3]: vec(Rd ⊗ R) @ map = e_R = ½ vee(Rdᵀ R − Rᵀ Rd) (both row-major)."""
    out = np.zeros((81, 3))
    # (Rdᵀ R)_{ab} = Σ_k Rd_{ka} R_{kb}; vee picks (2,1)−(1,2), (0,2)−(2,0), (1,0)−(0,1)
    for i, (a, b) in enumerate(((2, 1), (0, 2), (1, 0))):
        for k in range(3):
            out[(k * 3 + a) * 9 + k * 3 + b, i] += 0.5
            out[(k * 3 + b) * 9 + k * 3 + a, i] -= 0.5
    return out


def _cross_map() -> np.ndarray:
    """[9, 3]: vec(u ⊗ v) @ map = u × v."""
    out = np.zeros((9, 3))
    for i, (a, b) in enumerate(((1, 2), (2, 0), (0, 1))):
        out[a * 3 + b, i], out[b * 3 + a, i] = 1.0, -1.0
    return out


QUAT_TO_MATRIX, ATTITUDE_ERROR, CROSS = _quat_matrix_map(), _attitude_error_map(), _cross_map()


def outer(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Row-wise outer products [V, a·b] of [V, a] and [V, b]."""
    return (u[:, :, None] * v[:, None, :]).reshape(len(u), -1)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """[V, 4] unit quaternions (w, x, y, z; MuJoCo's order) → [V, 3, 3] rotation matrices (body → world)."""
    return (outer(q, q) @ QUAT_TO_MATRIX).reshape(-1, 3, 3)


class CascadedController:
    """Rotor thrusts [V, 4] that fly each vehicle to its waypoint and hold it there (zero yaw)."""

    def __init__(self, gains: Gains, mass: float, inertia: np.ndarray, rotors: np.ndarray, yaw_coefficient: float,
                 signs, max_thrust: float):
        self.g, self.mass, self.J, self.max_thrust = gains, mass, inertia, max_thrust
        x, y = rotors[:, 0], rotors[:, 1]
        mixer = np.stack([np.ones(4), y, -x, np.asarray(signs) * yaw_coefficient])  # [T, τx, τy, τz] = mixer · f
        self.unmix = np.linalg.inv(mixer).T  # f = wrench · unmix
        self.max_horizontal_accel = GRAVITY * np.tan(gains.max_tilt)
        self.torque_gain = np.concatenate([-gains.attitude * self.J.T, -gains.rate * self.J.T])  # [6, 3]

    def __call__(self, pos, vel, R, omega, waypoint) -> np.ndarray:
        """Thrusts from positions, world velocities, rotations [V, 3, 3] and body rates."""
        g = self.g
        v_cmd = g.position * (waypoint - pos)
        v_cmd[:, :2] *= np.minimum(1.0, g.max_speed / (np.hypot(v_cmd[:, 0], v_cmd[:, 1]) + 1e-9))[:, None]
        v_cmd[:, 2] = np.minimum(np.maximum(v_cmd[:, 2], -g.max_climb), g.max_climb)
        accel = g.velocity * (v_cmd - vel)
        accel[:, :2] *= np.minimum(1.0, self.max_horizontal_accel / (np.hypot(accel[:, 0], accel[:, 1]) + 1e-9))[:, None]
        accel[:, 2] += GRAVITY
        force = self.mass * accel  # desired thrust vector (world)
        # desired attitude: b3 along the force, zero yaw: b2 ∝ b3 × x̂ = (0, b3z, −b3y), b1 = b2 × b3
        b3 = force / np.sqrt((force * force).sum(1, keepdims=True))
        s = 1.0 / np.hypot(b3[:, 1], b3[:, 2])
        desired = np.empty((len(pos), 3, 3))
        desired[:, :, 2] = b3
        desired[:, 0, 1], desired[:, 1, 1], desired[:, 2, 1] = 0.0, b3[:, 2] * s, -b3[:, 1] * s
        desired[:, 0, 0] = (b3[:, 1] ** 2 + b3[:, 2] ** 2) * s
        desired[:, 1, 0], desired[:, 2, 0] = -b3[:, 0] * b3[:, 1] * s, -b3[:, 0] * b3[:, 2] * s
        e_R = outer(desired.reshape(-1, 9), R.reshape(-1, 9)) @ ATTITUDE_ERROR
        wrench = np.empty((len(pos), 4))
        wrench[:, 0] = (force * R[:, :, 2]).sum(1)  # collective thrust along the body z axis
        wrench[:, 1:] = np.concatenate([e_R, omega], 1) @ self.torque_gain + outer(omega, omega @ self.J.T) @ CROSS
        return np.minimum(np.maximum(wrench @ self.unmix, 0.0), self.max_thrust)
