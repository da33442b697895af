"""Where a returned controller decides, per node, over a domain's 2-D bounded observations (thesis Figs 4-3 and
4-5): the observations on which agent 0 left each node, over fresh rollouts, and each node's next node at every
point of a grid of observations, for a G-DICE controller on a discretized domain or an EPSCKO SK-FSA.
``experiments/evaluate.py --maps`` draws them."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch

from algorithms.fsc.controllers import ControllerSpace, FSCBatch, FSCPolicy
from algorithms.fsc.skfsa import SKFSA, SKFSAPolicy
from envs import make_env
from envs.capabilities import BoundedObservations
from envs.discretize import grid_index


@dataclass
class NodeMaps:
    low: list[float]
    high: list[float]
    points: torch.Tensor
    """[E, 2] the observations on which agent 0 left a node."""
    nodes: torch.Tensor
    """[E] the node it left."""
    next_node: torch.Tensor
    """[N, R, R] agent 0's next node (most probable, for an SK-FSA) from each node at each grid point (row: y)."""
    actions: list[int]
    """Agent 0's (most probable) macro-action of each node."""
    action_names: tuple[str, ...]


@torch.no_grad()
def node_maps(exp, run: Path, episodes: int = 2000, resolution: int = 80, seed: int = 4_242) -> NodeMaps:
    """The maps of the controller in ``run/policy.pt`` (module docstring)."""
    env = make_env(exp.env, num_envs=episodes, seed=seed)
    if not isinstance(env, BoundedObservations) or exp.info.obs_dim != 2:
        raise ValueError(f"--maps draws controllers over 2-D bounded observations; env={exp.info.name} has none")
    low, high = (b.double() for b in env.observation_bounds())
    saved = torch.load(run / "policy.pt", weights_only=False)
    axis = [torch.linspace(float(low[k]), float(high[k]), resolution, dtype=torch.float64) for k in range(2)]
    gy, gx = torch.meshgrid(axis[1], axis[0], indexing="ij")
    grid = torch.stack([gx, gy], -1).view(-1, 2)  # row-major over (y, x)
    n = exp.info.n_agents
    if exp.algo.name == "epscko":
        fsc = SKFSA.from_state(saved["best"])
        policy = SKFSAPolicy(fsc, episodes, [torch.Generator().manual_seed(seed)])
        rows = fsc.transitions(grid.view(1, -1, 1, 2).expand(1, grid.shape[0], n, 2).contiguous())
        next_node = rows[0, :, 0].argmax(-1).T  # [N, P]
        actions = fsc.act[0, 0].argmax(-1).tolist()

        def node_now():
            return policy.node.view(episodes, n)
    else:
        space = ControllerSpace(exp.info.n_actions, exp.info.obs_cardinality, int(saved["nodes"]),
                                saved["controller"] == "mealy")
        if space.mealy:
            raise ValueError("--maps draws Moore controllers (an action per node)")
        batch = FSCBatch(saved["act"].unsqueeze(0), saved["next"].unsqueeze(0), space)
        policy = FSCPolicy(batch, torch.zeros(episodes, dtype=torch.long))
        cells = grid_index(grid.float(), low.float(), high.float(), exp.env.discretize)
        next_node = saved["next"][0][:, cells]  # [N, P]
        actions = saved["act"][0, :, 0].tolist()

        def node_now():
            return policy.at % space.nodes
    td = env.reset()
    continuous = exp.algo.name == "epscko"
    seen = td.get(("agents", "observation" if continuous else "observation_index"))
    where = td.get(("agents", "observation")).double()
    init = torch.ones(episodes, dtype=torch.bool)
    points, nodes = [], []
    for t in range(exp.info.horizon):
        decide = env.decisions()
        before = node_now().clone()
        action = policy.act(seen, init, decide)
        if t > 0:
            mine = decide[:, 0]
            points.append(where[mine, 0])
            nodes.append(before[mine, 0])
        env.advance(action)
        seen = env.observation() if continuous else env.observation_index()
        where, init = env.observation().double(), torch.zeros_like(init)
    env.close()
    names = tuple(getattr(env, "action_names", ())) or tuple(str(a) for a in range(exp.info.max_actions))
    return NodeMaps(low.tolist(), high.tolist(), torch.cat(points), torch.cat(nodes),
                    next_node.reshape(-1, resolution, resolution), actions, names)


def draw_maps(maps: NodeMaps, path: Path, title: str) -> Path:
    """Two rows of one panel per node: where agent 0 left it (normalized counts) and its next node."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    N = maps.next_node.shape[0]
    fig, axes = plt.subplots(2, N, figsize=(2.4 * N, 5.0), squeeze=False)
    extent = [maps.low[0], maps.high[0], maps.low[1], maps.high[1]]
    cmap = plt.get_cmap("tab10", N)
    for q in range(N):
        mine = maps.points[maps.nodes == q]
        counts = torch.histogramdd(mine.float(), bins=[30, 30], range=extent).hist if mine.numel() else \
            torch.zeros(30, 30)
        axes[0, q].imshow((counts / counts.max().clamp(min=1)).T, origin="lower", extent=extent, cmap="viridis")
        axes[0, q].set_title(f"node {q}: {maps.action_names[maps.actions[q]]}\n{len(mine)} decisions", fontsize=8)
        axes[1, q].imshow(maps.next_node[q].numpy(), origin="lower", extent=extent, cmap=cmap, vmin=-0.5,
                          vmax=N - 0.5, interpolation="nearest")
        axes[1, q].set_title(f"node {q} → next node", fontsize=8)
        for row in (0, 1):
            axes[row, q].set_xticks([])
            axes[row, q].set_yticks([])
    handles = [plt.Rectangle((0, 0), 1, 1, color=cmap(q)) for q in range(N)]
    fig.legend(handles, [f"node {q}" for q in range(N)], loc="lower center", ncol=N, fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
