"""Multitask Dec-HDRQN by policy distillation (docs/SPEC.md §3.3, claim C5): ``algo=distill env=multitask``.

Two phases, both through the one runtime (``runtime/training.py``):

1. **Specialists** (unless ``algo.specialists`` names existing ones): for every task of ``env.tasks`` a Dec-HDRQN
   job (``algo.specialist`` options, ``algo.specialist_frames`` frames, the job's seeds, seed-batched when
   ``seeds`` > 1) runs in ``<run>/specialists/<task>/`` and leaves a teacher store (``algorithms/recurrent/
   teacher_store.py``) per seed. Task identity is used here only: each specialist trains on its own task.
2. **Distillation** (the standard training loop with :class:`Distill`): per agent one multitask recurrent network of
   the specialists' architecture, trained by supervised learning on τ-length traces drawn from every task's store
   (a uniformly drawn task per trace, then a uniform episode and start step, zero initial state as in CERT training;
   one draw per trace shared by the team's agents) with the KL loss of ``algorithms/distillation/loss.py`` at
   ``algo.temperature`` (NLL and MSE as options). The students never see the task: they read only observations,
   and are evaluated greedily on every task of the family (``eval_return[<task>]`` columns of ``metrics.csv``).
   The student also plays ``num_envs`` episodes of the family while it learns, ε-greedy with ``algo.epsilon``;
   those episodes are not learned from (they give the ``train_return`` column) and set the clock: the budget's
   frames are the student's frames, ``algo.updates_per_frame`` distillation updates each.

Seed-batched (``seeds`` > 1): the students of all seeds are the row blocks of one network, each with its own
generators, Adam state and stores (run s distils the specialists of seed s), one run directory per seed.
Resume: a job killed among the specialists continues the unfinished one; killed while distilling, it continues from
the distillation checkpoint (the stores are re-read from the specialists' directories).
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import torch
import yaml

from algorithms.base import Algorithm, BatchedRun, Procedure, seed_runs
from algorithms.distillation.loss import LOSSES, distillation_loss
from algorithms.recurrent.network import BACKWARDS
from algorithms.recurrent.per_run import PerRunAdam, UpdateCredit, clip_per_run
from algorithms.recurrent.stacked_q import StackedRecurrentQ
from algorithms.recurrent.teacher_store import STORE, load_store
from dectl.schema import ConfigError, param, prob
from envs import env_config, task_configs
from envs.base import EnvInfo
from envs.multitask import task_labels


@dataclass
class DistillConfig:
    """Policy distillation of per-task specialists into one multitask team."""

    name: str = param("distill", "algorithm name")
    loss: str = param("kl", "kl (softmax of the teacher at the temperature vs the student's), nll (teacher's "
                            "argmax as label) or mse (Q-value regression)", choices=LOSSES)
    temperature: float = param(0.01, "teacher temperature T of the kl loss (the student is at T = 1)", gt=0.0)
    lr: float = param(1e-3, "Adam learning rate", gt=0.0)
    trace_length: int = param(4, "τ: steps per sampled trace (as the specialists)", ge=1)
    batch_size: int = param(32, "traces per minibatch", ge=1)
    updates_per_frame: float = param(0.1, "distillation updates per student frame (the budget's frames)", gt=0.0)
    grad_clip: float = param(10.0, "gradient-norm clip (0 = none)", ge=0.0)
    num_envs: int = param(8, "episodes the student plays while it learns (not learned from)", ge=1)
    epsilon: float = prob(0.0, "exploration rate of the student's own episodes")
    backward: str = param("written", "gradients of the network: written or autograd (see algo=dec_hdrqn)",
                          choices=BACKWARDS)
    specialists: list[str] | None = param(None, "run directories of trained specialists, one per env.tasks entry "
                                                "in that order (each a run or a seed-batched job with teacher "
                                                "stores); null: train them in <run>/specialists/")
    specialist: dict[str, Any] = param(help="options of the specialists this run trains (an algo config, "
                                            "name dec_hdrqn or dec_drqn)", factory=lambda: {"name": "dec_hdrqn"})
    specialist_frames: int | None = param(None, "training frames of each specialist this run trains (null: the "
                                                "budget's frames / number of tasks, so that the specialists "
                                                "together see as many frames as the run)", ge=1)
    store_episodes: int = param(1_000, "episodes of each specialist's teacher store", ge=1)
    store_epsilon: float = prob(0.1, "exploration rate of the episodes recorded in the teacher stores")


def store_run(directory: str | Path, seed: int, key: str) -> Path:
    """The run directory of seed ``seed`` under ``directory`` (a run, or a seed-batched job) holding a store."""
    root = Path(directory)
    if not root.is_dir():
        raise ConfigError(f"{key}: {root} is not a directory.")
    found, seeds = [], set()
    for run in [root, *sorted(p for p in root.iterdir() if p.is_dir())]:
        config = run / ".hydra" / "config.yaml"
        if config.is_file():
            cfg = yaml.safe_load(config.read_text()) or {}
            if int(cfg.get("seeds", 1)) == 1:
                seeds.add(int(cfg.get("seed", 0)))
                if int(cfg.get("seed", 0)) == seed:
                    found.append(run)
    if len(found) > 1:
        raise ConfigError(f"{key}: {root} holds {len(found)} runs of seed {seed} ({', '.join(p.name for p in found)})"
                          "; name the specialist's own run or job directory.")
    if not seeds:
        raise ConfigError(f"{key}: {root} holds no run directory (no .hydra/config.yaml in it or its subdirectories).")
    if not found:
        raise ConfigError(f"{key}: {root} holds runs of seeds {sorted(seeds)}, none of seed {seed}: the specialists "
                          "must include every seed of this job.")
    if not (found[0] / STORE).is_file():
        raise ConfigError(f"{key}: {found[0]} holds no teacher store ({STORE}); train the specialists with "
                          "algo.teacher_store_episodes > 0, or leave algo.specialists null to train them here.")
    return found[0]


def check_specialists(dirs: list[str], tasks: list[Any], seeds: list[int]) -> None:
    """ConfigError where the specialists ``dirs`` do not match the family's tasks or the job's seeds."""
    if len(dirs) != len(tasks):
        listed = f"{len(dirs)} director{'y' if len(dirs) == 1 else 'ies'}"
        raise ConfigError(f"algo.specialists lists {listed} for the {len(tasks)} tasks of env.tasks (one per task, "
                          "in the same order).")
    labels = task_labels(tasks)
    for k, (directory, task) in enumerate(zip(dirs, tasks, strict=True)):
        for seed in seeds:
            run = store_run(directory, seed, f"algo.specialists[{k}]")
            cfg = yaml.safe_load((run / ".hydra" / "config.yaml").read_text())
            theirs = env_config(cfg["env"])
            if theirs != task:
                mine, other = dataclasses.asdict(task), dataclasses.asdict(theirs)
                detail = ", ".join(f"{f} {other.get(f)!r} (the task's: {mine.get(f)!r})"
                                   for f in dict.fromkeys([*other, *mine]) if other.get(f) != mine.get(f))
                raise ConfigError(f"algo.specialists[{k}] ({run}) was trained on another task than env.tasks[{k}] "
                                  f"({labels[k]}): {detail}; list one specialist per task, in the order of "
                                  "env.tasks.")


def specialist_frames(exp) -> int:
    """Each specialist's training frames: ``algo.specialist_frames``, or the budget's frames shared by the tasks."""
    return exp.algo.specialist_frames or max(1, exp.budget.frames // len(exp.env.tasks))


class DistillProcedure(Procedure):
    """Phase I (specialists, through the runtime) then Phase II (the standard training loop with :class:`Distill`)."""

    MARK = {"phase": "specialists"}
    runs_training_loop = True
    """Phase II is the standard training loop: the runtime checks the experiment for it too."""

    @classmethod
    def check(cls, exp) -> None:
        tasks = task_configs(exp.env)
        seeds = list(range(exp.top.seed, exp.top.seed + exp.top.seeds))
        if exp.algo.specialists is not None:
            check_specialists(exp.algo.specialists, tasks, seeds)
        else:
            cls._specialist_experiment(exp, 0)  # a bad algo.specialist fails now, not after the first task

    @staticmethod
    def _specialist_config(exp, k: int) -> dict:
        algo = exp.algo
        cfg = copy.deepcopy(exp.raw or {})
        cfg.update(resume=None, env=copy.deepcopy(exp.raw["env"]["tasks"][k]),
                   algo={"name": "dec_hdrqn", **algo.specialist, "teacher_store_episodes": algo.store_episodes,
                         "store_epsilon": algo.store_epsilon},
                   budget={**cfg["budget"], "frames": specialist_frames(exp)})
        return cfg

    @classmethod
    def _specialist_experiment(cls, exp, k: int):
        name = exp.algo.specialist.get("name", "dec_hdrqn")
        if name not in ("dec_hdrqn", "dec_drqn"):
            raise ConfigError(f"algo.specialist.name must be dec_hdrqn or dec_drqn (got {name!r}).")
        try:
            return exp.child(cls._specialist_config(exp, k))
        except ConfigError as err:
            raise ConfigError(f"algo.specialist (the specialist of env.tasks[{k}]): {err}") from None

    def _train_specialists(self, resumed: bool) -> list[str]:
        """Train every task's specialist (a resumed job: those not finished yet, the interrupted one from its
        checkpoint) in ``<run>/specialists/<task>/``; their directories."""
        exp, ctx = self.exp, self.ctx
        tasks = task_configs(exp.env)
        seeds = list(range(exp.top.seed, exp.top.seed + exp.top.seeds))
        dirs = []
        for k, label in enumerate(task_labels(tasks)):
            directory = ctx.run_dir / "specialists" / label
            dirs.append(str(directory))
            if resumed:
                try:
                    check_specialists([str(directory)], [tasks[k]], seeds)
                    continue  # trained and stored before the job was interrupted
                except ConfigError:
                    pass
            sub = self._specialist_experiment(exp, k)
            task = exp.raw["env"]["tasks"][k]
            overrides = [f"algo={sub.algo.name}", f"env={task['name']}",
                         *(f"env.{key}={value}" for key, value in task.items() if key != "name"),
                         f"budget.frames={specialist_frames(exp)}", f"seed={exp.top.seed}"]
            child = ctx.child_run(f"specialists/{label}", sub.raw, overrides)
            again = resumed and (child.path / "checkpoints" / "last.pt").is_file()
            ctx.run_child(sub, child.path, f"specialist {label}", again)
        return dirs

    def run(self):
        ctx = self.ctx
        resumed = ctx.resuming
        if ctx.saved_state == self.MARK:  # killed among the specialists: nothing of the distillation to resume
            ctx.discard_checkpoint()
        if not ctx.resuming:
            ctx.save_checkpoint(dict(self.MARK))
        dirs = self.exp.algo.specialists or self._train_specialists(resumed)
        return ctx.train(replace(self.exp, algo=replace(self.exp.algo, specialists=list(dirs))))


class Distill(Algorithm):
    """Students of the standard training loop: they act as Dec-HDRQN's networks do (a
    :class:`~algorithms.recurrent.stacked_q.StackedRecurrentQ`, ε = ``algo.epsilon``) and learn from the stores."""

    name = "distill"
    Config = DistillConfig
    metric_keys = ("loss", "agreement", "updates")
    procedure = DistillProcedure
    replays_policy = True
    smoke = {"specialist_frames": 400, "store_episodes": 16}
    batches_runs = True

    @classmethod
    def check_env(cls, info: EnvInfo) -> None:
        super().check_env(info)
        if info.name != "multitask":
            raise ConfigError(f"algo=distill distils a family of tasks: use env=multitask (env.tasks lists them), "
                              f"not env={info.name}.")

    @classmethod
    def runs_of(cls, config: DistillConfig, seed: int, seeds: int) -> list[BatchedRun]:
        return seed_runs(config, seed, seeds)

    def __init__(self, config: DistillConfig, info: EnvInfo, device, seed: int,
                 runs: list[BatchedRun] | None = None):
        super().__init__(config, info, device, seed)
        self.runs = runs or [BatchedRun("", seed, config)]
        K = self.K = len(self.runs)
        self.n = info.n_agents
        self.samplers = [torch.Generator(device=self.device) for _ in self.runs]
        for sampler, run in zip(self.samplers, self.runs, strict=True):
            sampler.manual_seed(int(run.seed) * 7919 + 1)
        self.core = StackedRecurrentQ(self.runs, info, self.device, self.rng, backward=config.backward)
        self.optimizer = PerRunAdam(self.core.net.flat, K, [config.lr] * K)
        self.updates = [0] * K
        self.credit = UpdateCredit(K, per_run=False)  # no warm-up: every run updates at every owed update
        self.stores = None  # a replayed student acts without its stores
        if config.specialists is not None:
            self._load_stores(config.specialists)

    @property
    def num_envs(self) -> int:
        return self.K * int(self.config.num_envs)

    @property
    def run_generators(self) -> list[torch.Generator]:
        return self.core.rngs

    def act(self, td, explore: bool):
        return self.core.act(td, [float(self.config.epsilon) if explore else 0.0] * self.K)

    def output_spec(self, batch: int):
        return self.core.output_spec(super().output_spec(batch), batch)

    def _load_stores(self, dirs: list[str]) -> None:
        """Per run: every task's store in one tensor (padded to the longest horizon), and each task's block."""
        self.stores = []
        for s in self.runs:
            parts = [load_store(store_run(d, s.seed, f"algo.specialists[{k}]") / STORE) for k, d in enumerate(dirs)]
            for k, part in enumerate(parts):
                if part["n_agents"] != self.n or part["obs_dim"] != self.info.obs_dim:
                    raise ConfigError(f"algo.specialists[{k}]: its store holds {part['n_agents']} agents with "
                                      f"{part['obs_dim']}-dimensional observations; the family has {self.n} with "
                                      f"{self.info.obs_dim}.")
            H = max(p["obs"].shape[1] for p in parts)

            def padded(x, H=H):
                return torch.nn.functional.pad(x, (0, 0, 0, 0, 0, H - x.shape[1]))

            counts = torch.tensor([p["obs"].shape[0] for p in parts])
            self.stores.append({
                "obs": torch.cat([padded(p["obs"]) for p in parts]).to(self.device),
                "q": torch.cat([padded(p["q"]) for p in parts]).to(self.device),
                "length": torch.cat([p["length"] for p in parts]).to(self.device),
                "offset": (counts.cumsum(0) - counts).to(self.device), "count": counts.to(self.device),
            })

    def _sample(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Traces of every run: obs [batch, τ, K·n, d], teacher Q [batch, τ, K·n, |A|], mask [batch, τ, K·n]."""
        c = self.config
        batch, trace = c.batch_size, c.trace_length
        obs, q, mask = [], [], []
        steps = torch.arange(trace, device=self.device)
        for store, g in zip(self.stores, self.samplers, strict=True):
            tasks = len(store["count"])
            task = torch.randint(0, tasks, (batch,), generator=g, device=self.device)
            u = torch.rand(2, batch, generator=g, device=self.device)
            episode = store["offset"][task] + (u[0] * store["count"][task]).long()
            length = store["length"][episode]
            start = (u[1] * length).long().clamp(max=length - 1)
            t = start.unsqueeze(1) + steps  # [batch, τ]
            valid = t < length.unsqueeze(1)
            t = t.clamp(max=store["obs"].shape[1] - 1)
            e = episode.unsqueeze(1).expand_as(t)
            obs.append(store["obs"][e, t] * valid[..., None, None])
            q.append(store["q"][e, t])
            mask.append(valid.unsqueeze(-1).expand(batch, trace, self.n).float())
        return torch.cat(obs, 2), torch.cat(q, 2), torch.cat(mask, 2)

    def learn(self, td) -> dict[str, float | list[float]]:
        """The student's step is not learned from; it earns ``updates_per_frame`` distillation updates per frame."""
        B = int(self.config.num_envs)
        self.frames += B
        if self.stores is None:
            raise RuntimeError("a student without teacher stores cannot learn (algo.specialists is not set)")
        sums, count = torch.zeros(2, self.K, dtype=torch.float64), 0
        for _ in self.credit.updates(B, [self.config.updates_per_frame], [True] * self.K):
            sums += self.update()
            count += 1
        if not count:
            return {}
        means = (sums / count).tolist()
        return self._per_run({"loss": means[0], "agreement": means[1]})

    def _per_run(self, out: dict[str, list]) -> dict:
        """Per-run lists as they are, or plain values when the job has one run."""
        return out if self.K > 1 else {key: v[0] for key, v in out.items()}

    def update(self) -> torch.Tensor:
        """One supervised step of every run; returns [2, K] (loss, agreement of the student's greedy action
        with the teacher's) per run."""
        c, K, net = self.config, self.K, self.core.net
        obs, teacher, mask = self._sample()
        q, _ = net(obs)
        valid = self.core.valid.repeat(K, 1)
        rows = distillation_loss(q, teacher, mask, c.loss, c.temperature, valid)  # [K·n]
        net.flat.grad = None
        rows.sum().backward()
        if c.grad_clip > 0:
            clip_per_run(net.flat.grad, K, c.grad_clip)
        self.optimizer.step(torch.ones(K, dtype=torch.bool))
        self.updates = [u + 1 for u in self.updates]
        with torch.no_grad():
            neg = torch.finfo(q.dtype).min
            same = (q.detach().masked_fill(~valid, neg).argmax(-1) == teacher.masked_fill(~valid, neg).argmax(-1))
            agree = (same.float() * mask).sum((0, 1)) / mask.sum((0, 1)).clamp(min=1)
        return torch.stack([rows.detach().view(K, -1).mean(1), agree.view(K, -1).mean(1)]).double().cpu()

    def diagnostics(self) -> dict[str, float | list[float]]:
        return self._per_run({"updates": [float(u) for u in self.updates]})

    def state_dict(self):
        return {
            **super().state_dict(),
            **self.core.state_dict(),
            "samplers": [g.get_state() for g in self.samplers],
            "net": self.core.net.flat.detach().clone(),
            "optimizer": self.optimizer.state_dict(),
            "updates": list(self.updates),
            "credit": self.credit.state_dict(),
        }

    def load_state_dict(self, state):
        super().load_state_dict(state)
        if len(state["updates"]) != self.K:
            raise ValueError(f"the checkpoint holds {len(state['updates'])} runs, this job {self.K}")
        self.core.load_state_dict(state)
        for g, saved in zip(self.samplers, state["samplers"], strict=True):
            g.set_state(saved)
        with torch.no_grad():
            self.core.net.flat.copy_(state["net"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.updates = [int(u) for u in state["updates"]]
        self.credit.load_state_dict(state["credit"])
