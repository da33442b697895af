"""The recurrent Q-networks of K independent runs of n agents, stacked as the row blocks of one network
(docs/SPEC.md §3.1; seed batching: docs/ARCHITECTURE.md "One run's outputs").

Run k's agents are rows ``[k·n, (k+1)·n)`` of the network's parameters, and its episodes the k-th block of a batch
(run-major): :meth:`StackedRecurrentQ.to_rows` and :meth:`~StackedRecurrentQ.from_rows` move between the batch's
layout [K·B, n, ...] and the network's [B, K·n, ...]. Each run's networks are initialised as a job of that run
alone initialises them (the global generator seeded with the run's seed), and each run explores with a generator
of its own. One policy step serves all K runs.

Dec-HDRQN (``dec_hdrqn.py``), the distillation students (``algorithms/distillation/distill.py``) and the recurrent
task-level learners (``task_learners.py``) each hold one.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded

from algorithms.base import BatchedRun
from algorithms.exploration import epsilon_greedy, valid_actions
from algorithms.recurrent.network import RecurrentQNetwork
from envs.base import GROUP, EnvInfo

State = tuple[torch.Tensor, torch.Tensor]


class StackedRecurrentQ:
    """The runs' networks (``net``, K·n agent rows), their acting generators (``rngs``) and valid actions [n, A].

    ``first`` becomes run 0's generator (the algorithm's own), re-seeded with run 0's seed like every other run's.
    """

    def __init__(self, runs: list[BatchedRun], info: EnvInfo, device, first: torch.Generator,
                 share_params: bool = False, backward: str = "written"):
        self.runs, self.info, self.device = runs, info, torch.device(device)
        K, n = self.K, self.n = len(runs), info.n_agents
        self.rngs = [first] + [torch.Generator(device=self.device) for _ in runs[1:]]
        for g, run in zip(self.rngs, runs, strict=True):
            g.manual_seed(int(run.seed))
        flats = []
        for run in runs:  # each run's networks are initialised as they would be alone
            torch.manual_seed(int(run.seed))
            flats.append(RecurrentQNetwork(n, info.obs_dim, info.max_actions, share_params).flat.data)
        self.net = RecurrentQNetwork(K * n, info.obs_dim, info.max_actions, share_params,
                                     backward=backward).to(self.device)
        with torch.no_grad():
            self.net.flat.copy_(torch.cat(flats))
        self.valid = valid_actions(info, self.device)

    @property
    def hidden(self) -> int:
        return self.net.hidden

    def to_rows(self, x: torch.Tensor) -> torch.Tensor:
        """[K·B, n, ...] (run-major episodes) → [B, K·n, ...] (the network's agent rows)."""
        K, n = self.K, self.n
        return x.reshape(K, -1, n, *x.shape[2:]).transpose(0, 1).reshape(-1, K * n, *x.shape[2:])

    def from_rows(self, x: torch.Tensor) -> torch.Tensor:
        """[B, K·n, ...] → [K·B, n, ...]."""
        K, n = self.K, self.n
        return x.reshape(-1, K, n, *x.shape[2:]).transpose(0, 1).reshape(-1, n, *x.shape[2:])

    def step(self, obs: torch.Tensor, state: State | None = None,
             reset: torch.Tensor | None = None) -> tuple[torch.Tensor, State]:
        """One step of every run's networks: ``obs`` [K·B, n, d] (row (b, i): what agent i's network sees), the
        entering ``state`` (h, c) [K·B, n, H] (None: zero) and ``reset`` [K·B, n] bool (start from zero there);
        returns the Q-values [K·B, n, |A|] and the new state."""
        rows = self.to_rows(obs)
        if state is None:
            h, c = self.net.initial_state(rows.shape[0], self.device)
        else:
            h, c = self.to_rows(state[0]), self.to_rows(state[1])
        q, (h, c) = self.net(rows.unsqueeze(1), (h, c), None if reset is None else self.to_rows(reset).unsqueeze(1))
        return self.from_rows(q[:, 0]), (self.from_rows(h), self.from_rows(c))

    @torch.no_grad()
    def q_values(self, td: TensorDictBase) -> torch.Tensor:
        """[K, B, n, |A|]: each run's Q-values after this step's observations (from the recurrent state the step
        carries, zeroed where ``is_init``); writes the new recurrent state into ``td``."""
        obs = td.get((GROUP, "observation"))
        h, c = td.get((GROUP, "rnn_h"), None), td.get((GROUP, "rnn_c"), None)
        is_init = td.get("is_init", None)
        reset = None if is_init is None else is_init.view(-1, 1).expand(-1, self.n)
        q, (h, c) = self.step(obs, None if h is None else (h, c), reset)
        td.set((GROUP, "rnn_h"), h)
        td.set((GROUP, "rnn_c"), c)
        return q.view(self.K, -1, self.n, q.shape[-1])

    @torch.no_grad()
    def act(self, td: TensorDictBase, epsilons: list[float]) -> TensorDictBase:
        """Each run's ε-greedy actions (``epsilons``, one per run; its own generator) into ``("agents", "action")``."""
        q = self.q_values(td)
        action = torch.cat([epsilon_greedy(q[k], self.valid, epsilons[k], self.rngs[k]) for k in range(self.K)])
        td.set((GROUP, "action"), action)
        return td

    def output_spec(self, spec: Composite, batch: int) -> Composite:
        """Declare the recurrent state that acting writes (``rnn_h``, ``rnn_c`` [batch, n, H]) in ``spec``."""
        for key in ("rnn_h", "rnn_c"):
            spec[GROUP, key] = Unbounded(shape=(batch, self.n, self.hidden), device=self.device)
        return spec

    def state_dict(self) -> dict:
        """The generators (the parameters are the holder's: its loss or optimiser keeps them)."""
        return {"rngs": [g.get_state() for g in self.rngs]}

    def load_state_dict(self, state: dict) -> None:
        for g, saved in zip(self.rngs, state["rngs"], strict=True):
            g.set_state(saved)
