"""Concurrent Experience Replay Trajectories — CERTs (docs/SPEC.md §3.2).

Each agent's experience ⟨o_t⁽ⁱ⁾, a_t⁽ⁱ⁾, r_t, o_{t+1}⁽ⁱ⁾, d_t⟩ is indexed by (episode e, step t). The storage
is one tensor per field with an agent dimension; agent i's buffer is the slice ``[..., i, ...]`` and nothing of
agent i's sample is read from another agent's slice. Observations are stored once per step with one extra slot per
episode for the last next-observation, so the footprint is capacity × (horizon + 1) × the per-step record.

* FIFO over whole episodes: the B episode streams of the training environment each fill their own episode slot;
  a finished episode becomes sampleable, and a new episode takes the oldest slot (evicting that whole episode).
* Concurrent sampling: all agents draw the same episodes and start steps, because every agent's sampler uses
  the same seed — no data is exchanged. ``concurrent=False`` gives each agent its own seed (the ablation).
* A trace of length τ that runs past its episode's end is zero-padded; padded steps have ``mask`` 0.

TorchRL's samplers draw one index set for one buffer; the shared-seed, per-agent-buffer semantics of CERTs are the
thesis's own, hence this module.
"""

from __future__ import annotations

import torch


class CERTBuffer:
    def __init__(self, capacity: int, horizon: int, n_agents: int, obs_dim: int, streams: int, seed: int,
                 concurrent: bool = True, device="cpu", state_size: int = 0):
        if capacity < streams + 1:
            raise ValueError(f"a CERT buffer of {capacity} episodes cannot hold {streams} episode streams "
                             "plus one finished episode")
        self.capacity, self.horizon, self.n = capacity, horizon, n_agents
        self.device = torch.device(device)
        E, H, n = capacity, horizon, n_agents
        self.obs = torch.zeros(E, H + 1, n, obs_dim, device=device)
        self.action = torch.zeros(E, H, n, dtype=torch.long, device=device)
        self.reward = torch.zeros(E, H, n, device=device)
        self.terminated = torch.zeros(E, H, n, dtype=torch.bool, device=device)
        self.length = torch.zeros(E, dtype=torch.long, device=device)
        self.complete = torch.zeros(E, dtype=torch.bool, device=device)
        # stored recurrent state entering each step (burn-in option): [E, H+1, n, 2·state_size]
        self.state = torch.zeros(E, H + 1, n, 2 * state_size, device=device) if state_size else None
        self.slot = torch.arange(streams, device=device)  # episode slot of each stream
        self.step = torch.zeros(streams, dtype=torch.long, device=device)
        self.next_slot = streams  # FIFO pointer
        self.concurrent = concurrent
        self.samplers = [torch.Generator(device=device) for _ in range(1 if concurrent else n)]
        for i, g in enumerate(self.samplers):
            g.manual_seed(seed * 7919 + i)
        self.episodes_added = 0

    @property
    def nbytes(self) -> int:
        tensors = (self.obs, self.action, self.reward, self.terminated, self.length, self.complete)
        tensors += (self.state,) if self.state is not None else ()
        return sum(t.numel() * t.element_size() for t in tensors)

    def __len__(self) -> int:
        return int(self.complete.sum())

    def add(self, obs, action, reward, next_obs, terminated, done, next_state=None) -> None:
        """One step of every stream: obs/next_obs [S, n, d], action [S, n], reward/terminated [S, n], done [S];
        with stored states, ``next_state`` [S, n, 2·hidden] is the recurrent state after this step's observation."""
        e, t = self.slot, self.step.clamp(max=self.horizon - 1)
        if self.state is not None:
            self.state[e, t + 1] = next_state
        self.obs[e, t] = obs
        self.action[e, t] = action
        self.reward[e, t] = reward
        self.terminated[e, t] = terminated
        self.obs[e, t + 1] = next_obs
        self.step += 1
        finished = done.nonzero().squeeze(-1)
        for s in finished.tolist():  # few per step: episodes end rarely relative to steps
            ep = int(self.slot[s])
            self.length[ep] = int(self.step[s])
            self.complete[ep] = True
            self.episodes_added += 1
            new = self.next_slot
            self.next_slot = (self.next_slot + 1) % self.capacity
            while new in self.slot.tolist():  # never hand out a slot another stream is still filling
                new = self.next_slot
                self.next_slot = (self.next_slot + 1) % self.capacity
            self.complete[new] = False
            self.length[new] = 0
            if self.state is not None:
                self.state[new, 0] = 0.0  # episodes start from the zero state
            self.slot[s] = new
            self.step[s] = 0

    def sample(self, batch: int, trace: int, burn_in: int = 0) -> dict[str, torch.Tensor]:
        """Traces of length τ: obs [batch, τ+1, n, d], action/reward/terminated/mask [batch, τ, n], plus the
        sampled ``episode`` and ``start`` indices [batch, n]. With ``burn_in`` b > 0 (stored states only), also the
        b observations before the start, ``burn_obs`` [batch, b, n, d], the stored state entering the first of them,
        ``burn_state`` [batch, n, 2·hidden], and ``burn_reset`` [batch, b, n] (True at an episode's first step; the
        prefix of a trace starting before step b is left-padded, the padding's output discarded by that reset)."""
        episodes = self.complete.nonzero().squeeze(-1)
        if episodes.numel() == 0:
            raise RuntimeError("the CERT buffer holds no finished episode yet")
        picks, starts = [], []
        for g in self.samplers:
            k = torch.randint(0, episodes.numel(), (batch,), generator=g, device=self.device)
            ep = episodes[k]
            u = torch.rand(batch, generator=g, device=self.device)
            picks.append(ep)
            starts.append((u * self.length[ep]).long().clamp(max=self.length[ep] - 1))
        ep = torch.stack(picks, -1).expand(batch, self.n)  # [batch, n]
        start = torch.stack(starts, -1).expand(batch, self.n)
        offsets = torch.arange(trace + 1, device=self.device)
        t = start.unsqueeze(1) + offsets.view(1, -1, 1)  # [batch, τ+1, n]
        length = self.length[ep].unsqueeze(1)
        valid = t[:, :trace] < length  # [batch, τ, n]
        obs_valid = t <= length  # the observation after the last step is still real
        t_obs = torch.minimum(t, length)
        t_step = t[:, :trace].clamp(max=self.horizon - 1)
        agent = torch.arange(self.n, device=self.device).view(1, 1, -1)
        e_obs, e_step = ep.unsqueeze(1).expand_as(t_obs), ep.unsqueeze(1).expand_as(t_step)
        out = {}
        if burn_in:
            if self.state is None:
                raise RuntimeError("burn-in needs a CERT buffer that stores recurrent states (state_size > 0)")
            first = start - burn_in  # [batch, n], may be negative
            tb = first.unsqueeze(1) + torch.arange(burn_in, device=self.device).view(1, -1, 1)  # [batch, b, n]
            e_b = ep.unsqueeze(1).expand_as(tb)
            out["burn_obs"] = self.obs[e_b, tb.clamp(min=0), agent] * (tb >= 0).unsqueeze(-1)
            out["burn_reset"] = tb == 0
            out["burn_state"] = self.state[ep, first.clamp(min=0), agent[0, 0]] * (first >= 0).unsqueeze(-1)
        return {
            **out,
            "obs": self.obs[e_obs, t_obs, agent] * obs_valid.unsqueeze(-1),
            "action": self.action[e_step, t_step, agent] * valid,
            "reward": self.reward[e_step, t_step, agent] * valid,
            "terminated": self.terminated[e_step, t_step, agent] & valid,
            "mask": valid.float(),
            "episode": ep,
            "start": start,
        }

    def state_dict(self) -> dict:
        return {
            **({"state": self.state} if self.state is not None else {}),
            "obs": self.obs, "action": self.action, "reward": self.reward, "terminated": self.terminated,
            "length": self.length, "complete": self.complete, "slot": self.slot, "step": self.step,
            "next_slot": self.next_slot, "episodes_added": self.episodes_added,
            "samplers": [g.get_state() for g in self.samplers],
        }

    def load_state_dict(self, state: dict) -> None:
        for key in ("obs", "action", "reward", "terminated", "length", "complete", "slot", "step"):
            getattr(self, key).copy_(state[key])
        if self.state is not None:
            self.state.copy_(state["state"])
        self.next_slot, self.episodes_added = int(state["next_slot"]), int(state["episodes_added"])
        for g, s in zip(self.samplers, state["samplers"], strict=True):
            g.set_state(s)
