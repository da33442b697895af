"""Experiment loggers chosen by ``logger=`` (csv, tensorboard, wandb, rerun).

``metrics.csv`` in the run directory is always written (it is what ``report.py`` reads); a logger adds a second sink
(the :class:`~dectl.context.Logger` interface). TensorBoard and W&B go through TorchRL's loggers. The rerun logger writes ``<run dir>/run.rrd`` with
the training scalars on the ``frames`` timeline and, for each evaluation, a replay of the first evaluation episodes:
agents' and targets' grid cells per step on the ``eval_step`` timeline, or for a physics domain (one with
``replay()``, the quadrotors) 3-D vehicle poses per physics step, waypoints, target and, where offscreen rendering
works, camera frames on the ``physics_step`` timeline; for a driving domain (one with ``road_scene()``) the lane
markings once, every vehicle's box, heading and id per decision step, and with ``env.render`` the rendered frame.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dectl.context import Logger
from dectl.schema import param
from envs.capabilities import HasGridPositions, HasPhysicsReplay, HasRoadScene


@dataclass
class LoggerConfig:
    name: str = param("csv", "second sink besides metrics.csv", choices=("csv", "tensorboard", "wandb", "rerun"))
    project: str = param("dectl", "W&B project name (offline mode: nothing leaves the machine)")
    replay_episodes: int = param(1, "rerun: evaluation episodes replayed per evaluation", ge=0)


class TorchRLLogger(Logger):
    """Any TorchRL logger with ``log_scalar(name, value, step)``."""

    def __init__(self, logger):
        self.logger = logger

    def log(self, row, frames):
        for key, value in row.items():
            if isinstance(value, int | float) and not (isinstance(value, float) and math.isnan(value)):
                self.logger.log_scalar(key, float(value), step=frames)


class RerunLogger(Logger):
    def __init__(self, run_dir: Path, replay_episodes: int, run_name: str):
        import rerun as rr

        self.rr = rr
        self.replay_episodes = replay_episodes
        rr.init("dectl", recording_id=run_name, spawn=False)
        self.path = run_dir / "run.rrd"
        rr.save(str(self.path))
        self._eval = 0

    def log(self, row, frames):
        self.rr.set_time("frames", sequence=frames)
        for key, value in row.items():
            if isinstance(value, int | float) and not (isinstance(value, float) and math.isnan(value)):
                self.rr.log(f"metrics/{key}", self.rr.Scalars(float(value)))

    def begin_eval(self, frames):
        self._eval = frames

    def eval_step(self, env, t, running=None):
        running = [True] * env.batch_size[0] if running is None else running.cpu().tolist()
        if isinstance(env, HasPhysicsReplay):
            return self._physics_replay(env, t, running)
        if isinstance(env, HasRoadScene):
            return self._road_replay(env, t, running)
        if not isinstance(env, HasGridPositions) or self.replay_episodes == 0:
            return
        positions = env.positions
        rr = self.rr
        rr.set_time("eval_step", sequence=t)
        groups = positions()
        colors = {"agents": [40, 120, 255], "targets": [230, 60, 40], "goals": [60, 180, 80]}
        for j in range(min(self.replay_episodes, env.batch_size[0])):
            if not running[j]:  # the slot has moved on to a new episode
                continue
            for group, xy in groups.items():
                rr.log(
                    f"eval/frames_{self._eval}/episode_{j}/{group}",
                    rr.Points2D(xy[j].float().cpu().numpy() + 0.5, radii=0.3, colors=colors.get(group)),
                )

    def _physics_replay(self, env, t, running):
        """3-D replay of a physics domain: vehicle poses per physics step, waypoints, target, camera frames — of each
        replayed slot's first episode only."""
        rr, k = self.rr, min(self.replay_episodes, env.batch_size[0])
        if k == 0:
            return
        root = f"eval/frames_{self._eval}"
        if t == 0:
            env.start_replay(k)
            self._physics_step = 0
            self._live = running[:k]
            for j in range(k):
                rr.log(f"{root}/episode_{j}/lattice", rr.Points3D(env.lattice(), radii=0.06, colors=[150, 150, 150]),
                       static=True)
                for i in range(env.n_agents):
                    rr.log(f"{root}/episode_{j}/quadrotor_{i}/body",
                           rr.Boxes3D(half_sizes=[[0.2, 0.2, 0.05]], colors=[[40, 120, 255]]), static=True)
        live = self._live  # the slots whose first episode the recorded epoch (the previous step) belonged to
        self._live = running[:k]
        for epoch in env.replay():
            for step in range(epoch["position"].shape[0]):
                rr.set_time("physics_step", sequence=self._physics_step)
                self._physics_step += 1
                for j in range(k):
                    if not live[j]:
                        continue
                    for i in range(env.n_agents):
                        w, x, y, z = epoch["quaternion"][step, j, i]
                        rr.log(f"{root}/episode_{j}/quadrotor_{i}",
                               rr.Transform3D(translation=epoch["position"][step, j, i],
                                              quaternion=rr.Quaternion(xyzw=[x, y, z, w])))  # MuJoCo: w first
                    if step == 0:
                        rr.log(f"{root}/episode_{j}/waypoints", rr.Points3D(epoch["waypoint"][j], radii=0.08,
                                                                             colors=[60, 180, 80]))
                        rr.log(f"{root}/episode_{j}/target", rr.Points3D(epoch["target"][j:j + 1], radii=0.25,
                                                                          colors=[230, 60, 40]))
        frame = env.render_frame(0) if running[0] else None
        if frame is not None:
            rr.set_time("physics_step", sequence=self._physics_step)
            rr.log(f"{root}/episode_0/camera", rr.Image(frame))

    def _road_replay(self, env, t, running):
        """2-D road replay of a driving domain: lanes once; vehicles (controlled blue with their ids, traffic grey,
        crashed red) as oriented boxes with heading arrows, per decision step."""
        rr, k = self.rr, min(self.replay_episodes, env.batch_size[0])
        if k == 0:
            return
        root = f"eval/frames_{self._eval}"
        rr.set_time("eval_step", sequence=t)
        if t == 0:
            env.start_replay(k)
            self._live = running[:k]
            lanes = env.lane_markings()
            for j in range(k):
                rr.log(f"{root}/episode_{j}/lanes", rr.LineStrips2D(lanes, colors=[160, 160, 160], radii=0.08),
                       static=True)
        live, self._live = self._live, running[:k]
        scenes = env.road_scene(list(range(k)))
        for j in range(k):
            if running[j]:
                scene = scenes[j]
            elif live[j] and j in env.final_scenes:  # the step that ended it (the slot has restarted since)
                scene = env.final_scenes.pop(j)
            else:
                continue
            boxes, direction = vehicle_boxes(scene)
            colors = [[230, 60, 40] if crashed else [40, 120, 255] if car >= 0 else [140, 140, 140]
                      for car, crashed in zip(scene["car"].tolist(), scene["crashed"].tolist(), strict=True)]
            labels = [f"car_{car}" if car >= 0 else "" for car in scene["car"].tolist()]
            rr.log(f"{root}/episode_{j}/vehicles", rr.LineStrips2D(boxes, colors=colors, labels=labels, radii=0.1))
            rr.log(f"{root}/episode_{j}/headings", rr.Arrows2D(origins=scene["position"],
                                                               vectors=direction * scene["length"][:, None] * 0.6,
                                                               colors=colors))
        frame = env.render_frame(0) if running[0] else None
        if frame is not None:
            rr.log(f"{root}/episode_0/camera", rr.Image(frame))

    def close(self):
        self.rr.disconnect()  # flushes and closes run.rrd


def vehicle_boxes(scene: dict) -> tuple[list, np.ndarray]:
    """Each vehicle's outline (a closed polyline of its 4 corners) and unit heading vector [N, 2]."""
    heading = scene["heading"]
    forward = np.stack([np.cos(heading), np.sin(heading)], -1)
    left = np.stack([-np.sin(heading), np.cos(heading)], -1)
    half_l, half_w = scene["length"][:, None] / 2, scene["width"][:, None] / 2
    p = scene["position"]
    corners = [p + forward * half_l + left * half_w, p - forward * half_l + left * half_w,
               p - forward * half_l - left * half_w, p + forward * half_l - left * half_w]
    boxes = np.stack(corners + corners[:1], 1)  # [N, 5, 2]
    return list(boxes), forward


def make_logger(config: LoggerConfig, run_dir: Path, run_name: str) -> Logger:
    if config.name == "tensorboard":
        from torchrl.record.loggers import TensorboardLogger

        return TorchRLLogger(TensorboardLogger(exp_name=run_name, log_dir=str(run_dir / "tensorboard")))
    if config.name == "wandb":
        os.environ.setdefault("WANDB_MODE", "offline")
        os.environ.setdefault("WANDB_SILENT", "true")
        from torchrl.record.loggers import WandbLogger

        return TorchRLLogger(
            WandbLogger(exp_name=run_name, offline=True, save_dir=str(run_dir), project=config.project)
        )
    if config.name == "rerun":
        return RerunLogger(run_dir, config.replay_episodes, run_name)
    return Logger()
