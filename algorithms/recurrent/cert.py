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

* Runs: one buffer may hold K independent runs' buffers (``seed`` and ``concurrent`` lists of K): run k's
  agents are the agent columns ``[k·n, (k+1)·n)``, its streams the k-th block of the streams, and it keeps its own
  episode slots, FIFO pointer and samplers, so its slots and draws are those of a buffer of its own.

TorchRL's samplers draw one index set for one buffer; the shared-seed, per-agent-buffer semantics of CERTs are the
thesis's own, hence this module.
"""

from __future__ import annotations

import torch


class CERTBuffer:
    def __init__(self, capacity: int, horizon: int, n_agents: int, obs_dim: int, streams: int,
                 seed: int | list[int], concurrent: bool | list[bool] = True, device="cpu", state_size: int = 0):
        seeds = [int(seed)] if isinstance(seed, int) else [int(x) for x in seed]
        K = self.runs = len(seeds)
        flags = [bool(concurrent)] * K if isinstance(concurrent, bool) else [bool(c) for c in concurrent]
        if capacity < streams + 1:
            raise ValueError(f"a CERT buffer of {capacity} episodes cannot hold {streams} episode streams "
                             "plus one finished episode")
        if len(flags) != K:
            raise ValueError(f"{len(flags)} concurrent flags for {K} runs")
        self.capacity, self.horizon, self.n = capacity, horizon, n_agents
        self.device = torch.device(device)
        E, H, n = capacity, horizon, n_agents
        self.obs = torch.zeros(E, H + 1, K * n, obs_dim, device=device)
        self.action = torch.zeros(E, H, K * n, dtype=torch.long, device=device)
        self.reward = torch.zeros(E, H, K * n, device=device)
        self.terminated = torch.zeros(E, H, K * n, dtype=torch.bool, device=device)
        self.length = torch.zeros(E, K, dtype=torch.long, device=device)
        self.complete = torch.zeros(E, K, dtype=torch.bool, device=device)
        # stored recurrent state entering each step (burn-in option): [E, H+1, K·n, 2·state_size]
        self.state = torch.zeros(E, H + 1, K * n, 2 * state_size, device=device) if state_size else None
        self.slot = torch.arange(streams, device=device).repeat(K, 1)  # [K, streams]: episode slot of each stream
        self.step = torch.zeros(K, streams, dtype=torch.long, device=device)
        self.next_slot = [streams] * K  # FIFO pointers
        self.concurrent = flags if K > 1 else flags[0]
        self._columns = (torch.arange(K, device=device).view(K, 1, 1) * n + torch.arange(n, device=device))
        self.samplers = []  # per run: one generator (concurrent) or one per agent
        for s, conc in zip(seeds, flags, strict=True):
            gens = [torch.Generator(device=device) for _ in range(1 if conc else n)]
            for i, g in enumerate(gens):
                g.manual_seed(s * 7919 + i)
            self.samplers.append(gens)
        self.episodes_added = [0] * K

    @property
    def nbytes(self) -> int:
        tensors = (self.obs, self.action, self.reward, self.terminated, self.length, self.complete)
        tensors += (self.state,) if self.state is not None else ()
        return sum(t.numel() * t.element_size() for t in tensors)

    def __len__(self) -> int:
        return int(self.complete.sum())

    def finished(self) -> list[int]:
        """Finished (sampleable) episodes held, per run."""
        return self.complete.sum(0).tolist()

    def add(self, obs, action, reward, next_obs, terminated, done, next_state=None) -> None:
        """One step of every stream: obs/next_obs [S, n, d], action [S, n], reward/terminated [S, n], done [S]
        (with K runs, S = K × streams, run-major); with stored states, ``next_state`` [S, n, 2·hidden] is
        the recurrent state after this step's observation."""
        K, streams = self.slot.shape
        e = self.slot.unsqueeze(-1)  # [K, streams, 1]
        t = self.step.clamp(max=self.horizon - 1).unsqueeze(-1)
        col = self._columns  # [K, 1, n]

        def per_run(x):
            return x.reshape(K, streams, *x.shape[1:])

        if self.state is not None:
            self.state[e, t + 1, col] = per_run(next_state)
        self.obs[e, t, col] = per_run(obs)
        self.action[e, t, col] = per_run(action)
        self.reward[e, t, col] = per_run(reward)
        self.terminated[e, t, col] = per_run(terminated)
        self.obs[e, t + 1, col] = per_run(next_obs)
        self.step += 1
        finished = done.nonzero().squeeze(-1)
        for flat in finished.tolist():  # few per step: episodes end rarely relative to steps
            k, s = divmod(flat, streams)
            slots = self.slot[k]
            ep = int(slots[s])
            self.length[ep, k] = int(self.step[k, s])
            self.complete[ep, k] = True
            self.episodes_added[k] += 1
            new = self.next_slot[k]
            self.next_slot[k] = (new + 1) % self.capacity
            taken = slots.tolist()
            while new in taken:  # never hand out a slot another stream is still filling
                new = self.next_slot[k]
                self.next_slot[k] = (new + 1) % self.capacity
            self.complete[new, k] = False
            self.length[new, k] = 0
            if self.state is not None:
                self.state[new, 0, k * self.n : (k + 1) * self.n] = 0.0  # episodes start from the zero state
            slots[s] = new
            self.step[k, s] = 0

    def abandon_in_flight(self) -> None:
        """Drop the episodes being filled (their environment restarted them): every stream starts its slot anew."""
        self.step.zero_()
        if self.state is not None:
            for k in range(self.runs):
                self.state[self.slot[k], 0, k * self.n : (k + 1) * self.n] = 0.0

    def sample(self, batch: int, trace: int, burn_in: int = 0, active: list[bool] | None = None
               ) -> dict[str, torch.Tensor]:
        """Traces of length τ: obs [batch, τ+1, K·n, d], action/reward/terminated/mask [batch, τ, K·n], plus the
        sampled ``episode`` and ``start`` indices [batch, K·n]. ``active`` (per run) leaves a run's samplers
        untouched and gives it episode 0, step 0 (a run that does not learn this step). With ``burn_in`` b > 0
        (stored states only), also the b observations before the start, ``burn_obs`` [batch, b, K·n, d], the stored
        state entering the first of them, ``burn_state`` [batch, K·n, 2·hidden], and ``burn_reset`` [batch, b, K·n]
        (True at an episode's first step; the prefix of a trace starting before step b is left-padded, the
        padding's output discarded by that reset)."""
        K, n = self.runs, self.n
        picks, starts = [], []
        for k, gens in enumerate(self.samplers):
            if active is not None and not active[k]:
                zero = torch.zeros(batch, n, dtype=torch.long, device=self.device)
                picks.append(zero)
                starts.append(zero)
                continue
            episodes = self.complete[:, k].nonzero().squeeze(-1)
            if episodes.numel() == 0:
                raise RuntimeError("the CERT buffer holds no finished episode yet")
            length = self.length[:, k]
            ep_k, start_k = [], []
            for g in gens:
                i = torch.randint(0, episodes.numel(), (batch,), generator=g, device=self.device)
                ep = episodes[i]
                u = torch.rand(batch, generator=g, device=self.device)
                ep_k.append(ep)
                start_k.append((u * length[ep]).long().clamp(max=length[ep] - 1))
            picks.append(torch.stack(ep_k, -1).expand(batch, n))
            starts.append(torch.stack(start_k, -1).expand(batch, n))
        ep = torch.cat(picks, -1)  # [batch, K·n]
        start = torch.cat(starts, -1)
        agent = torch.arange(K * n, device=self.device)
        run = agent // n
        offsets = torch.arange(trace + 1, device=self.device)
        t = start.unsqueeze(1) + offsets.view(1, -1, 1)  # [batch, τ+1, K·n]
        length = self.length[ep, run].unsqueeze(1)
        valid = t[:, :trace] < length  # [batch, τ, K·n]
        obs_valid = t <= length  # the observation after the last step is still real
        t_obs = torch.minimum(t, length)
        t_step = t[:, :trace].clamp(max=self.horizon - 1)
        agent = agent.view(1, 1, -1)
        e_obs, e_step = ep.unsqueeze(1).expand_as(t_obs), ep.unsqueeze(1).expand_as(t_step)
        out = {}
        if burn_in:
            if self.state is None:
                raise RuntimeError("burn-in needs a CERT buffer that stores recurrent states (state_size > 0)")
            first = start - burn_in  # [batch, K·n], may be negative
            tb = first.unsqueeze(1) + torch.arange(burn_in, device=self.device).view(1, -1, 1)  # [batch, b, K·n]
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
            "next_slot": list(self.next_slot), "episodes_added": list(self.episodes_added),
            "samplers": [[g.get_state() for g in gens] for gens in self.samplers],
        }

    def load_state_dict(self, state: dict) -> None:
        for key in ("obs", "action", "reward", "terminated", "length", "complete", "slot", "step"):
            getattr(self, key).copy_(state[key].view_as(getattr(self, key)))
        if self.state is not None:
            self.state.copy_(state["state"])
        self.next_slot = [int(x) for x in state["next_slot"]]
        self.episodes_added = [int(x) for x in state["episodes_added"]]
        for gens, states in zip(self.samplers, state["samplers"], strict=True):
            for g, s in zip(gens, states, strict=True):
                g.set_state(s)
