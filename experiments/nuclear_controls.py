"""The controls of claim C11 on ``env=nuclear`` (docs/SPEC.md §2.10): what a searched controller must beat.

    python experiments/nuclear_controls.py [--episodes 20000] [--seed 12345]

Discounted return, mean ± s.e. over fresh episodes, of three policies no search produced: uniformly random
macro-actions; a blind cycle (navigate to the waste zone, correct the position, collect, navigate to the base, again
— a 4-node controller that ignores its observations); and the cycle steered by the observed position (collect where
the observation lies inside a small region, correct the position elsewhere).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

from envs import make_env  # noqa: E402
from envs.evaluation import discounted_returns  # noqa: E402
from envs.nuclear import (  # noqa: E402
    ACTIONS,
    COLLECT,
    CORRECT_POSITION,
    NAVIGATE_BASE,
    NAVIGATE_WASTE,
    SMALL_RADIUS,
    WASTE,
)

CYCLE = {NAVIGATE_WASTE: CORRECT_POSITION, CORRECT_POSITION: COLLECT, COLLECT: NAVIGATE_BASE,
         NAVIGATE_BASE: NAVIGATE_WASTE}


class Scripted:
    """The cycle, optionally steered: ``act(obs, is_init, decide)`` for ``discounted_returns``."""

    def __init__(self, steered: bool):
        self.steered, self.last = steered, None
        self.centres = torch.tensor(WASTE, dtype=torch.float32)

    def act(self, obs: torch.Tensor, is_init: torch.Tensor, decide: torch.Tensor) -> torch.Tensor:
        if self.last is None or bool(is_init.all()):
            self.last = torch.full(decide.shape, NAVIGATE_WASTE, dtype=torch.long)
            return self.last
        new = self.last.clone()
        for now, then in CYCLE.items():
            new[self.last == now] = then
        if self.steered:
            inside = ((obs.unsqueeze(-2) - self.centres).norm(dim=-1) < SMALL_RADIUS).any(-1)
            landed = (self.last == NAVIGATE_WASTE) | (self.last == CORRECT_POSITION)
            new = torch.where(landed, torch.where(inside, COLLECT, CORRECT_POSITION), new)
        self.last = torch.where(decide, new, self.last)
        return self.last


def controls(episodes: int, seed: int) -> dict[str, tuple[float, float]]:
    g = torch.Generator().manual_seed(seed)
    policies = {"uniform": lambda obs, init, decide: torch.randint(0, len(ACTIONS), decide.shape, generator=g),
                "blind cycle": Scripted(False).act, "cycle steered by the observation": Scripted(True).act}
    out = {}
    for name, act in policies.items():
        env = make_env({"name": "nuclear"}, num_envs=episodes, seed=seed)
        returns = discounted_returns(act, env, env.info.gamma, seed, continuous=True)
        out[name] = (float(returns.mean()), float(returns.std() / episodes**0.5))
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20_000)
    parser.add_argument("--seed", type=int, default=12_345)
    args = parser.parse_args(argv)
    for name, (mean, se) in controls(args.episodes, args.seed).items():
        print(f"{name}: {mean:.3f} ± {se:.3f}")


if __name__ == "__main__":
    main()
