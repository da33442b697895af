"""Many worlds of quadrotors in one MuJoCo scene, flown by the cascaded controller at the physics rate.

:class:`Worlds` owns one ``MjModel``/``MjData`` holding ``W`` worlds of ``n`` vehicles each (``model.scene_xml``) and
flies one decision epoch at a time (:meth:`Worlds.fly`): every vehicle flies to its waypoint, a world's epoch ends
when each of its vehicles has finished its macro-action (waypoint reached within the tolerance, or the hover time
held; early finishers keep hovering) or one of them crashed, or at the timeout. A finished world is frozen (its
state is put back after every later physics step) until the slowest world is done, so a world's trajectory does not
depend on the others.

Rotor thrusts reach the bodies as the equivalent body wrench in ``xfrc_applied`` (``actuation="forces"``) — the
scene's site-transmission motors compute a Jacobian over every degree of freedom of the scene per actuator, which
costs O(worlds²) per step in one scene — or through the MJCF's four thrust motors per vehicle
(``actuation="motors"``, used to check that both fly the same trajectories).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
import torch

from envs.quadrotor.control import CascadedController, Gains, quat_to_matrix
from envs.quadrotor.model import ROTOR_SIGNS, Airframe, scene_xml

WORLD_GAP = 50.0
"""metres between neighbouring worlds along x (no vehicle gets near another world)"""


@dataclass(frozen=True)
class Layout:
    """Where the waypoints are: a rows×cols lattice ``spacing`` apart, vehicle i flying at ``altitudes[i]``."""

    rows: int
    cols: int
    spacing: float
    altitudes: tuple[float, ...]

    @property
    def cells(self) -> int:
        return self.rows * self.cols

    def cell_xy(self) -> np.ndarray:
        """[cells, 2] (x, y) of each cell (cell = row·cols + col; x grows with col, y with row)."""
        r, c = np.divmod(np.arange(self.cells), self.cols)
        return np.stack([c * self.spacing, r * self.spacing], -1).astype(float)


@dataclass
class Epoch:
    """Outcome of one decision epoch, per world [W] or per vehicle [W, n]."""

    duration: np.ndarray
    reached: np.ndarray
    crashed: np.ndarray
    physics_steps: int


class Worlds:
    def __init__(self, worlds: int, layout: Layout, *, timestep: float, gains: Gains, tolerance: float,
                 hover_time: float, crash_tilt: float, frame: Airframe = Airframe(), actuation: str = "forces"):
        n = len(layout.altitudes)
        self.W, self.n, self.V = worlds, n, worlds * n
        self.layout, self.frame, self.actuation = layout, frame, actuation
        self.tolerance, self.hover_time, self.cos_crash = tolerance, hover_time, math.cos(crash_tilt)
        self.model = mujoco.MjModel.from_xml_string(scene_xml(
            worlds=worlds, n=n, rows=layout.rows, cols=layout.cols, spacing=layout.spacing,
            altitudes=list(layout.altitudes), timestep=timestep, frame=frame, world_gap=WORLD_GAP,
            motors=actuation == "motors"))
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.dt = float(m.opt.timestep)
        self.bodies = np.array([m.body(f"w{w}_q{i}").id for w in range(worlds) for i in range(n)])
        self.targets = np.array([m.body_mocapid[m.body(f"target_{w}").id] for w in range(worlds)])
        self.hull_vehicle = np.full(m.ngeom, -1)
        self.hull_vehicle[[m.geom(f"w{w}_q{i}_hull").id for w in range(worlds) for i in range(n)]] = np.arange(self.V)
        self.qpos = self.data.qpos.reshape(self.V, 7)  # views: free joints only, in vehicle order
        self.qvel = self.data.qvel.reshape(self.V, 6)
        self.offset = np.zeros((self.V, 3))
        self.offset[:, 0] = np.repeat(np.arange(worlds) * WORLD_GAP, n)
        self.altitude = np.tile(np.asarray(layout.altitudes, float), worlds)
        body = self.bodies[0]
        self.mass = float(m.body_subtreemass[body])
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, m.body_iquat[body])
        rot = rot.reshape(3, 3)
        inertia = rot @ np.diag(m.body_inertia[body]) @ rot.T  # body frame
        com = m.body_ipos[body]
        self.rotor_arms = frame.rotor_positions() - com[:2]
        self.controller = CascadedController(gains, self.mass, inertia, self.rotor_arms, frame.yaw_coefficient,
                                             ROTOR_SIGNS, frame.max_thrust)
        self.yaw_per_newton = np.asarray(ROTOR_SIGNS) * frame.yaw_coefficient
        self.wind = np.zeros((self.V, 3))
        self.trace_worlds = 0
        self.trace: list[np.ndarray] = []

    # ---------------------------------------------------------------- state
    def place(self, worlds: np.ndarray, cells: np.ndarray) -> None:
        """Put the vehicles of ``worlds`` [k] at rest, level, over their ``cells`` [k, n]."""
        v = (worlds[:, None] * self.n + np.arange(self.n)).reshape(-1)
        self.qpos[v] = 0.0
        self.qpos[v, :3] = self.waypoints(worlds, cells).reshape(-1, 3)
        self.qpos[v, 3] = 1.0
        self.qvel[v] = 0.0

    def waypoints(self, worlds: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """[k, n, 3] scene coordinates of the waypoints over ``cells`` [k, n] of ``worlds`` [k]."""
        xy = self.layout.cell_xy()[cells]
        v = worlds[:, None] * self.n + np.arange(self.n)
        return np.concatenate([xy + self.offset[v, :2], self.altitude[v][..., None]], -1)

    def set_targets(self, cells: np.ndarray) -> None:
        """Move the ground-target markers of every world to ``cells`` [W]."""
        xy = self.layout.cell_xy()[cells]
        self.data.mocap_pos[self.targets, 0] = xy[:, 0] + self.offset[:: self.n, 0]
        self.data.mocap_pos[self.targets, 1] = xy[:, 1]

    def state(self) -> dict[str, torch.Tensor]:
        """The physics state of every world as tensors (checkpoints load them with ``weights_only``)."""
        return {"qpos": torch.tensor(self.data.qpos), "qvel": torch.tensor(self.data.qvel),
                "wind": torch.tensor(self.wind), "mocap_pos": torch.tensor(self.data.mocap_pos)}

    def load_state(self, state: dict[str, torch.Tensor]) -> None:
        self.data.qpos[:] = state["qpos"].numpy()
        self.data.qvel[:] = state["qvel"].numpy()
        self.data.mocap_pos[:] = state["mocap_pos"].numpy()
        self.wind[:] = state["wind"].numpy()

    def poses(self) -> tuple[np.ndarray, np.ndarray]:
        """Scene positions [W, n, 3] (world offsets removed) and quaternions [W, n, 4] (w, x, y, z)."""
        return ((self.qpos[:, :3] - self.offset).reshape(self.W, self.n, 3),
                self.qpos[:, 3:].reshape(self.W, self.n, 4).copy())

    # -------------------------------------------------------------- control
    def control(self, waypoint: np.ndarray) -> None:
        """Run the controller on the current state and apply its rotor thrusts for the next physics step."""
        R = quat_to_matrix(self.qpos[:, 3:])
        thrust = self.controller(self.qpos[:, :3], self.qvel[:, :3], R, self.qvel[:, 3:], waypoint)
        if self.actuation == "motors":
            self.data.ctrl[:] = thrust.reshape(-1)
            self.data.xfrc_applied[self.bodies, :3] = self.wind
            return
        torque_body = np.stack([thrust @ self.rotor_arms[:, 1], -(thrust @ self.rotor_arms[:, 0]),
                                thrust @ self.yaw_per_newton], -1)
        wrench = np.concatenate([R[:, :, 2] * thrust.sum(1, keepdims=True) + self.wind,
                                 (R @ torque_body[:, :, None])[:, :, 0]], 1)
        self.data.xfrc_applied[self.bodies] = wrench

    def tilted(self) -> np.ndarray:
        """[V] vehicles tilted beyond the crash limit (cos tilt = world z of the body z axis = 1 − 2(x² + y²))."""
        q = self.qpos[:, 3:]
        return 1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2) < self.cos_crash

    def hover_check(self, seconds: float, kick: float = 0.0, settle: float = 0.0) -> float:
        """Hold every vehicle over its first cell for ``seconds`` after a ``kick``: a vertical velocity of ``kick`` m/s
        and a roll rate of 2·``kick`` rad/s. Returns the worst altitude error (m) after ``settle`` seconds (inf if
        the state diverged or a vehicle crashed)."""
        self.place(np.arange(self.W), np.zeros((self.W, self.n), dtype=int))
        goal = self.qpos[:, :3].copy()
        self.qvel[:, 2] = kick
        self.qvel[:, 3] = 2 * kick
        worst = 0.0
        for step in range(int(round(seconds / self.dt))):
            self.control(goal)
            mujoco.mj_step(self.model, self.data)
            if not np.isfinite(self.qpos).all() or self.tilted().any():
                return math.inf
            if (step + 1) * self.dt > settle:
                worst = max(worst, float(np.abs(self.qpos[:, 2] - goal[:, 2]).max()))
        return worst

    # --------------------------------------------------------------- epochs
    def fly(self, waypoint: np.ndarray, hover: np.ndarray, timeout: float, active: np.ndarray | None = None) -> Epoch:
        """One decision epoch: fly vehicles to ``waypoint`` [W, n, 3] (scene coordinates); ``hover`` [W, n] marks
        hover macro-actions (done after ``hover_time``); worlds not ``active`` [W] stay frozen."""
        W, n, V = self.W, self.n, self.V
        goal = waypoint.reshape(V, 3)
        hover_v = hover.reshape(V)
        frozen = np.zeros(W, bool) if active is None else ~active
        frozen_v = np.repeat(frozen, n)
        saved_q, saved_v = self.qpos.copy(), self.qvel.copy()
        elapsed = np.zeros(W)
        finished = np.zeros(V, bool)
        crashed = np.zeros(V, bool)
        tol2 = self.tolerance**2
        steps, max_steps = 0, int(math.ceil(timeout / self.dt - 1e-9))
        while steps < max_steps:
            steps += 1
            self.control(goal)
            mujoco.mj_step(self.model, self.data)
            if frozen_v.any():
                self.qpos[frozen_v] = saved_q[frozen_v]
                self.qvel[frozen_v] = saved_v[frozen_v]
            elapsed[~frozen] += self.dt
            if self.trace_worlds:
                self.trace.append(self.qpos[: self.trace_worlds * n].copy())
            crashed |= self.tilted() & ~frozen_v
            if self.data.ncon:
                geoms = self.hull_vehicle[np.concatenate([self.data.contact.geom1, self.data.contact.geom2])]
                touched = np.zeros(V, bool)
                touched[geoms[geoms >= 0]] = True
                crashed |= touched & ~frozen_v
            close = ((self.qpos[:, :3] - goal) ** 2).sum(1) < tol2
            finished |= np.where(hover_v, np.repeat(elapsed, n) >= self.hover_time - 1e-9, close)
            done = (finished | crashed).reshape(W, n).all(1) | crashed.reshape(W, n).any(1)
            newly = done & ~frozen
            if newly.any():
                frozen |= newly
                frozen_v = np.repeat(frozen, n)
                saved_q[frozen_v], saved_v[frozen_v] = self.qpos[frozen_v], self.qvel[frozen_v]
                if frozen.all():
                    break
        return Epoch(elapsed, finished.reshape(W, n), crashed.reshape(W, n), steps)
