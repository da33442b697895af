"""Per-session task families of the teaching domains (docs/SPEC.md §2.3–2.5, §3.5): one task per batch slot, drawn
when the environment is built and kept for every episode of that slot, so that a memorized answer is useless.

A task is (permutation, mirror, size):

* ``permute_actions`` — the agents' action labels pass through a permutation drawn per slot and shared by the team
  (a teacher's values are in the student's labels); no observation shows it;
* ``mirror`` — the layout is mirrored (Hallway: start and goal swap ends; Room: the corners rotate), shared by the team;
* ``sizes`` — [lo, hi]: the Hallway's length or the Room's side drawn from that range (observations are sized for hi).

``split`` names the part of the family a slot draws from. The held-out tasks are those with a held-out permutation
(the last ⌊held_out · A!⌋ permutations of an order shuffled with ``split_seed``) or a size of ``test_sizes``; ``train``
draws from the rest, ``test`` only from the held-out tasks (``all``: from every task). Without held-out
permutations or sizes (``TaskFamily.held_out_tasks`` = 0, e.g. a team whose action spaces differ, or
⌊held_out · A!⌋ = 0), train and test are the same tasks.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass

import torch

from dectl.schema import ConfigError, check_ranges, param

SPLITS = ("all", "train", "test")


@dataclass
class FamilyConfig:
    """Per-session randomization of a teaching domain (``envs/task_family.py``)."""

    permute_actions: bool = param(False, "permute the action labels per session (shared by the team, hidden)")
    mirror: bool = param(False, "mirror the layout per session (Hallway: goal at either end; Room: any corner)")
    sizes: list[int] | None = param(None, "[lo, hi]: Hallway length / Room side drawn per session (null: fixed)")
    test_sizes: list[int] = param(help="sizes of the range only the test split draws", factory=list)
    held_out: float = param(0.5, "fraction of the permutations only the test split draws", ge=0.0, lt=1.0)
    split: str = param("all", "which tasks the sessions draw: all, train or test (held out)", choices=SPLITS)
    split_seed: int = param(0, "seed of the order that picks the held-out permutations")

    @property
    def active(self) -> bool:
        return self.permute_actions or self.mirror or self.sizes is not None


def check_task_family(family: FamilyConfig, prefix: str, *, min_size: int, unit: str, can_mirror: bool,
                 can_resize: bool, n_actions: tuple[int, ...]) -> None:
    """One-sentence errors for a family the domain cannot hold (its ranges included)."""
    key = f"{prefix}.family"
    check_ranges(family, key)
    if family.mirror and not can_mirror:
        raise ConfigError(f"{key}.mirror: this domain has no mirrored layouts.")
    if family.sizes is not None:
        if not can_resize:
            raise ConfigError(f"{key}.sizes: this domain has no sizes to draw.")
        if len(family.sizes) != 2 or family.sizes[0] > family.sizes[1]:
            raise ConfigError(f"{key}.sizes must be [lo, hi] with lo ≤ hi (got {family.sizes}).")
        if family.sizes[0] < min_size:
            raise ConfigError(f"{key}.sizes cannot hold the agents: {unit} {family.sizes[0]} is below {min_size}.")
    bad = [s for s in family.test_sizes if family.sizes is None or not family.sizes[0] <= s <= family.sizes[1]]
    if bad:
        raise ConfigError(f"{key}.test_sizes {bad} lie outside {key}.sizes ({family.sizes}).")
    if family.sizes is not None and set(family.test_sizes) >= set(range(family.sizes[0], family.sizes[1] + 1)):
        raise ConfigError(f"{key}.test_sizes hold every size of {key}.sizes: the train split would be empty.")
    if family.permute_actions and len(set(n_actions)) > 1:
        raise ConfigError(f"{key}.permute_actions: the agents' action spaces differ ({list(n_actions)}); a shared "
                          "permutation needs one action space.")


def randomized(env_cfg, n_actions: tuple[int, ...]):
    """``env_cfg`` with its family extended to the domain's richest randomization: permuted labels where the agents
    share one action space, mirrored layouts where the domain has them (None: the domain draws no tasks)."""
    family = getattr(env_cfg, "family", None)
    if family is None:
        return None
    family = dataclasses.replace(family, permute_actions=family.permute_actions or len(set(n_actions)) == 1,
                                 mirror=family.mirror or type(env_cfg).MIRRORS)
    return dataclasses.replace(env_cfg, family=family)


def with_split(env_cfg, split: str):
    """``env_cfg`` drawing the tasks of ``split`` (train, test or all)."""
    return dataclasses.replace(env_cfg, family=dataclasses.replace(env_cfg.family, split=split))


class TaskFamily:
    """The tasks of a family and the slots' draws: ``perm`` [B, A] (label → the domain's action), ``mirror`` [B],
    ``size`` [B] (int64)."""

    def __init__(self, family: FamilyConfig, n_actions: int, n_mirrors: int, default_size: int):
        self.config = family
        perms = list(itertools.permutations(range(n_actions))) if family.permute_actions else [tuple(range(n_actions))]
        order = torch.randperm(len(perms), generator=torch.Generator().manual_seed(family.split_seed)).tolist()
        k = math.floor(family.held_out * len(perms)) if family.permute_actions else 0
        held_perms = set(order[len(perms) - k:]) if k else set()
        self.held_permutations = k
        sizes = range(family.sizes[0], family.sizes[1] + 1) if family.sizes is not None else [default_size]
        mirrors = range(n_mirrors) if family.mirror else [0]
        tasks = [(p, m, s) for p in range(len(perms)) for m in mirrors for s in sizes]
        held = [p in held_perms or s in family.test_sizes for p, _, s in tasks]
        self.held_out_tasks = sum(held)  # tasks only the test split draws (0: it draws the training tasks)
        chosen = {"all": tasks, "train": [t for t, h in zip(tasks, held, strict=True) if not h],
                  "test": [t for t, h in zip(tasks, held, strict=True) if h] or tasks}[family.split]
        self.perms = torch.tensor(perms, dtype=torch.long)
        self.tasks = torch.tensor(chosen, dtype=torch.long)  # [T, 3]: permutation index, mirror, size
        self.max_size = max(sizes)

    def draw(self, env) -> dict[str, torch.Tensor]:
        """One task per slot of ``env`` (a BatchedDecPOMDP), drawn from its own generator(s)."""
        B = env.batch_size[0]
        index = env.randint(len(self.tasks), B).cpu()
        task = self.tasks[index]
        return {"perm": self.perms[task[:, 0]].to(env.device), "mirror": task[:, 1].to(env.device),
                "size": task[:, 2].to(env.device)}


def labels_to_actions(perm: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """The domain's actions [B, n] of the learners' labels ``action`` [B, n] under per-slot permutations [B, A]."""
    return perm.gather(1, action)


def actions_to_labels(perm: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """A mask over the domain's actions [B, n, A] re-indexed by label: out[b, i, a] = mask[b, i, perm[b, a]]."""
    return mask.gather(2, perm.unsqueeze(1).expand(-1, mask.shape[1], -1))
