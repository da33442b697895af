"""Dec-HDRQN pieces: the hysteretic loss, the per-agent recurrent network and the CERT buffer (docs/SPEC.md §3.1–3.2)."""

from __future__ import annotations

import pytest
import torch
from conftest import smoke_config
from tensordict import TensorDict
from torch import nn

from algorithms.recurrent.cert import CERTBuffer
from algorithms.recurrent.hysteretic_loss import HystereticDQNLoss
from algorithms.recurrent.network import RecurrentQNetwork
from dectl.outputs import read_metrics
from dectl.schema import ConfigError
from envs import make_env
from runtime.config import validate
from runtime.run import run_experiment


class LinearQ(nn.Module):
    """Q(o) = o @ W per agent, no recurrence: makes losses computable by hand."""

    def __init__(self, weight):
        super().__init__()
        self.weight = nn.Parameter(weight.clone())  # [n, d, A]

    def forward(self, obs, state=None, reset=None, weights=None, constant=None):
        weight = self.weight if weights is None else weights["weight"]
        if constant is not None:  # the constant weights' agents follow the others along the agent dimension
            obs, weight = torch.cat([obs, obs], 2), torch.cat([weight, constant["weight"].detach()])
        return torch.einsum("btnd,nda->btna", obs, weight), state


def batch_of(obs, action, reward, terminated, mask):
    b = obs.shape[0]
    return TensorDict({"obs": obs, "action": action, "reward": reward, "terminated": terminated, "mask": mask},
                      batch_size=[b])


def one_step(q_now, q_next, action, reward, terminated=False):
    """A trace of τ = 1 for one agent with 2 actions: one-hot observations pick the rows of W."""
    weight = torch.tensor([[q_now, q_next]], dtype=torch.float32)  # [n=1, d=2, A=2]
    obs = torch.tensor([[[[1.0, 0.0]], [[0.0, 1.0]]]])  # [b=1, τ+1=2, n=1, d=2]
    return LinearQ(weight), batch_of(obs, torch.tensor([[[action]]]), torch.tensor([[[reward]]]),
                                     torch.tensor([[[terminated]]]), torch.ones(1, 1, 1))


def test_loss_equals_the_hand_computed_value():
    net, batch = one_step([0.5, 2.0], [1.0, 3.0], action=1, reward=1.0)
    loss = HystereticDQNLoss(net, gamma=0.9, beta=0.4)
    # double DQN: argmax of online Q at the next step is action 1 (3.0); the target copy equals it at creation
    delta = 1.0 + 0.9 * 3.0 - 2.0
    assert loss(batch)["loss"].item() == pytest.approx(delta**2)
    net, batch = one_step([0.5, 5.0], [1.0, 3.0], action=1, reward=1.0)  # δ = 3.7 − 5 = −1.3 < 0
    loss = HystereticDQNLoss(net, gamma=0.9, beta=0.4)
    assert loss(batch)["loss"].item() == pytest.approx(0.4 * 1.3**2)


def test_terminal_steps_do_not_bootstrap():
    net, batch = one_step([0.5, 2.0], [1.0, 3.0], action=0, reward=1.0, terminated=True)
    assert HystereticDQNLoss(net, gamma=0.9)(batch)["loss"].item() == pytest.approx((1.0 - 0.5) ** 2)


@pytest.mark.parametrize("q_taken,scale", [(5.0, 0.25), (0.0, 1.0)])
def test_negative_td_gradients_are_scaled_by_beta(q_taken, scale):
    grads = []
    for beta in (1.0, 0.25):
        net, batch = one_step([0.0, q_taken], [1.0, 3.0], action=1, reward=1.0)
        HystereticDQNLoss(net, gamma=0.9, beta=beta)(batch)["loss"].backward()
        grads.append(net.weight.grad[0, 0, 1].item())
    assert grads[1] == pytest.approx(scale * grads[0])


def test_padded_steps_add_no_loss_and_no_gradient():
    torch.manual_seed(0)
    net = LinearQ(torch.randn(1, 3, 2))
    obs = torch.randn(4, 3, 1, 3)
    action = torch.randint(0, 2, (4, 2, 1))
    reward = torch.randn(4, 2, 1)
    term = torch.zeros(4, 2, 1, dtype=torch.bool)
    mask = torch.ones(4, 2, 1)
    mask[:, 1] = 0.0

    def loss_and_grad(reward):
        net.weight.grad = None
        loss = HystereticDQNLoss(net, 0.9)(batch_of(obs, action, reward, term, mask))["loss"]
        loss.backward()
        return loss.item(), net.weight.grad.clone()

    reward2 = reward.clone()
    reward2[:, 1] = 100.0  # garbage in padded steps
    (loss, grad), (loss2, grad2) = loss_and_grad(reward), loss_and_grad(reward2)
    assert loss == pytest.approx(loss2) and torch.allclose(grad, grad2)


def test_written_out_loss_gradient_matches_finite_differences():
    from algorithms.recurrent.hysteretic_loss import _HystereticTD

    torch.manual_seed(0)
    b, tau, n, A = 6, 3, 2, 4
    q = torch.randn(b, tau + 1, n, A, dtype=torch.double, requires_grad=True)
    target = torch.randn(b, tau, n, dtype=torch.double)
    action = torch.randint(0, A, (b, tau, n))
    mask = (torch.rand(b, tau, n) < 0.8).double()
    assert torch.autograd.gradcheck(lambda q: _HystereticTD.apply(q, target, action, mask, 0.3)[0], (q,))


def test_agent_loss_has_no_gradient_wrt_teammate_parameters():
    torch.manual_seed(0)
    net = RecurrentQNetwork(n_agents=3, obs_dim=4, n_actions=5)
    q, _ = net(torch.randn(8, 5, 3, 4))
    q[..., 1, :].sum().backward()  # agent 1's outputs only
    for p in net.parameters():
        assert p.grad[1].abs().sum() > 0
        assert p.grad[0].abs().sum() == 0 and p.grad[2].abs().sum() == 0


def test_recurrent_state_resets_where_episodes_start():
    torch.manual_seed(0)
    net = RecurrentQNetwork(n_agents=2, obs_dim=3, n_actions=4)
    obs = torch.randn(1, 4, 2, 3)
    reset = torch.zeros(1, 4, 2, dtype=torch.bool)
    reset[:, 2] = True
    q_full, _ = net(obs, reset=reset)
    q_tail, _ = net(obs[:, 2:])
    assert torch.allclose(q_full[:, 2:], q_tail, atol=1e-6)


def filled_buffer(concurrent=True, episodes=30, capacity=50, streams=2, seed=0, order=None):
    """Two streams with episodes of length 3 and 5; obs encode (episode id · 100 + step). ``order`` collects the
    ids of finished episodes in completion order."""
    buf = CERTBuffer(capacity, horizon=6, n_agents=2, obs_dim=1, streams=streams, seed=seed, concurrent=concurrent)
    step = torch.zeros(streams, dtype=torch.long)
    lengths = torch.tensor([3, 5])
    finished = 0
    episode_id = torch.arange(streams)
    next_id = streams
    while finished < episodes:
        done = step + 1 >= lengths
        obs = (episode_id * 100 + step).float().view(streams, 1, 1).expand(streams, 2, 1)
        buf.add(obs, torch.zeros(streams, 2, dtype=torch.long), torch.ones(streams, 2), obs + 1,
                done.unsqueeze(-1).expand(streams, 2), done)
        for s in done.nonzero().squeeze(-1).tolist():
            if order is not None:
                order.append(int(episode_id[s]))
            episode_id[s] = next_id
            next_id += 1
        step = torch.where(done, 0, step + 1)
        finished += int(done.sum())
    return buf


def test_cert_samples_are_concurrent_across_agents():
    s = filled_buffer().sample(256, trace=4)
    assert torch.equal(s["episode"][:, 0], s["episode"][:, 1])
    assert torch.equal(s["start"][:, 0], s["start"][:, 1])
    assert torch.equal(s["obs"][..., 0, :], s["obs"][..., 1, :])


def test_non_concurrent_ablation_samples_independently():
    s = filled_buffer(concurrent=False).sample(256, trace=4)
    assert (s["episode"][:, 0] != s["episode"][:, 1]).float().mean() > 0.5


def test_traces_past_the_episode_end_are_zero_padded_and_masked():
    s = filled_buffer().sample(512, trace=4)
    mask = s["mask"][:, :, 0]
    assert (mask[:, 0] == 1).all(), "a trace starts on a real step"
    assert (mask[:, 1:] <= mask[:, :-1]).all(), "padding only at the end"
    assert (mask == 0).any() and (mask == 1).all(1).any()
    assert (s["reward"][:, :, 0][mask == 0] == 0).all()
    # the observation after the last real step is kept (bootstrapping on truncation), later ones are zero
    last = mask.sum(1).long()
    obs = s["obs"][:, :, 0, 0]
    assert (obs.gather(1, last.unsqueeze(1)) != 0).all()
    after = torch.arange(5).unsqueeze(0) > last.unsqueeze(1)
    assert (obs[after] == 0).all()


def test_fifo_evicts_whole_oldest_episodes():
    order = []
    buf = filled_buffer(episodes=200, capacity=10, order=order)
    kept = buf.complete[:, 0].nonzero().squeeze(-1)
    ids = (buf.obs[kept, 0, 0, 0] // 100).long().tolist()
    assert sorted(ids) == sorted(order[-len(ids):]), "the buffer holds the most recent finished episodes"
    assert len(ids) >= 10 - 2, "all slots but those of the episodes in progress"
    for e in kept.tolist():  # whole episodes: every step of each kept episode is still there
        L = int(buf.length[e, 0])
        assert torch.equal(buf.obs[e, :L, 0, 0] % 100, torch.arange(L).float())


def test_bad_hyperparameters_are_refused():
    env = {"name": "mast"}
    with pytest.raises(ConfigError, match="algo.trace_length must be ≥ 1"):
        validate(smoke_config(env, {"name": "dec_hdrqn", "trace_length": 0}))
    with pytest.raises(ConfigError, match=r"algo.beta must be > 0.0 and ≤ 1.0"):
        validate(smoke_config(env, {"name": "dec_hdrqn", "beta": 0.0}))
    with pytest.raises(ConfigError, match="algo.buffer_episodes .* must hold at least one minibatch"):
        validate(smoke_config(env, {"name": "dec_hdrqn", "buffer_episodes": 8}))


@pytest.mark.slow
def test_dec_hdrqn_learns_the_coordination_game(tmp_path):

    algo = {"name": "dec_hdrqn", "num_envs": 16, "batch_size": 16, "buffer_episodes": 400, "warmup_episodes": 16,
            "epsilon_frames": 1500, "updates_per_frame": 0.1, "trace_length": 1, "target_update_every": 20}
    cfg = smoke_config({"name": "repeated_game", "preset": "coordination"}, algo, frames=3000, eval_every=500)
    summary = run_experiment(validate(cfg), tmp_path).summary
    assert summary["final_success"] == 1.0


@pytest.mark.slow
def test_seeded_dec_hdrqn_solves_mast_3x3_with_a_small_budget(tmp_path):
    """12k frames: seeds 0-5 all reach a success rate of 0.95-1.0 (at 8k frames, 0.84-1.0). The random floor is the
    same statistic (the last evaluation, 100 episodes) after fewer frames: a random policy does not learn."""
    budget = {"frames": 12000, "eval_every": 2000, "eval_episodes": 100, "checkpoint_every": 12000}
    env = {"name": "mast", "grid": 3}
    algo = {"name": "dec_hdrqn", "num_envs": 32, "epsilon_frames": 4000, "warmup_episodes": 32}
    learned = run_experiment(validate(smoke_config(env, algo, **budget)), tmp_path / "learned").summary
    floor = {**budget, "frames": 2000}
    chance = run_experiment(validate(smoke_config(env, {"name": "random"}, **floor)), tmp_path / "random").summary
    assert learned["final_success"] >= 0.9
    assert learned["final_discounted_return"] > 2 * chance["final_discounted_return"]  # ≈ 0.7 vs ≈ 0.25


def test_beta_one_matches_torchrl_double_dqn_loss():
    from torchrl.data import Categorical
    from torchrl.modules import QValueActor
    from torchrl.objectives import DQNLoss
    from torchrl.objectives.utils import ValueEstimators

    torch.manual_seed(0)
    b, d, A, gamma = 16, 3, 4, 0.9
    weight = torch.randn(1, d, A)
    obs, next_obs = torch.randn(b, d), torch.randn(b, d)
    action = torch.randint(0, A, (b,))
    reward = torch.randn(b)
    terminated = torch.rand(b) < 0.3
    ours = HystereticDQNLoss(LinearQ(weight), gamma, beta=1.0)
    trace = batch_of(torch.stack([obs, next_obs], 1).unsqueeze(2), action.view(b, 1, 1), reward.view(b, 1, 1),
                     terminated.view(b, 1, 1), torch.ones(b, 1, 1))

    linear = nn.Linear(d, A, bias=False)
    linear.weight.data.copy_(weight[0].T)
    actor = QValueActor(linear, in_keys=["observation"], spec=Categorical(A))
    theirs = DQNLoss(actor, loss_function="l2", delay_value=True, double_dqn=True)
    theirs.make_value_estimator(ValueEstimators.TD0, gamma=gamma)
    td = TensorDict({
        "observation": obs, "action": action,
        "next": {"observation": next_obs, "reward": reward.view(b, 1), "done": terminated.view(b, 1),
                 "terminated": terminated.view(b, 1)},
    }, batch_size=[b])
    ours_loss, theirs_loss = ours(trace)["loss"], theirs(td)["loss"]
    assert ours_loss.item() == pytest.approx(theirs_loss.item(), rel=1e-5)
    ours_loss.backward()
    theirs_loss.backward()
    assert torch.allclose(ours.value_network_params["weight"].grad[0].T, linear.weight.grad, rtol=1e-4, atol=1e-6)


@pytest.mark.slow
def test_resume_mid_training_reproduces_the_uninterrupted_run(tmp_path):
    import math


    algo = {"name": "dec_hdrqn", "num_envs": 4, "batch_size": 8, "buffer_episodes": 16, "warmup_episodes": 2,
            "updates_per_frame": 0.1, "target_update_every": 5}

    def cfg(frames):
        return smoke_config({"name": "mast", "grid": 3}, algo, frames=frames, eval_every=200, checkpoint_every=200)

    run_experiment(validate(cfg(600)), tmp_path / "split")
    run_experiment(validate(cfg(1200)), tmp_path / "split", resume=True)
    run_experiment(validate(cfg(1200)), tmp_path / "whole")

    def rows(name):
        return [{k: None if math.isnan(v) else v for k, v in r.items() if k != "wall_time_s"}
                for r in read_metrics(tmp_path / name / "metrics.csv")]

    split, whole = rows("split"), rows("whole")
    assert [r["frames"] for r in split] == [0, 200, 400, 600, 800, 1000, 1200]
    assert split[-1]["updates"] > 0
    assert split == whole


def test_burn_in_samples_the_stored_state_and_the_prefix_before_each_trace():
    streams = 2
    buf = CERTBuffer(50, horizon=6, n_agents=2, obs_dim=1, streams=streams, seed=0, state_size=1)
    lengths, step, episode_id = torch.tensor([3, 5]), torch.zeros(streams, dtype=torch.long), torch.arange(streams)
    for _ in range(60):
        done = step + 1 >= lengths
        code = (episode_id * 100 + step).float()
        obs = code.view(streams, 1, 1).expand(streams, 2, 1)
        state = (code + 1).view(streams, 1, 1).expand(streams, 2, 2)  # the state after observing step t
        buf.add(obs, torch.zeros(streams, 2, dtype=torch.long), torch.ones(streams, 2), obs + 1,
                done.unsqueeze(-1).expand(streams, 2), done, state)
        episode_id = torch.where(done, episode_id + streams, episode_id)
        step = torch.where(done, 0, step + 1)
    s = buf.sample(256, trace=2, burn_in=2)
    start, ep_code = s["start"][:, 0], s["obs"][:, 0, 0, 0] - s["start"][:, 0]  # episode id · 100
    first = start - 2
    stored = torch.where(first >= 0, ep_code + first, torch.zeros_like(ep_code))  # state entering step `first`
    assert torch.equal(s["burn_state"][:, 0, 0], torch.where(first > 0, stored, torch.zeros_like(stored)))
    for k in range(2):
        t = first + k
        assert torch.equal(s["burn_obs"][:, k, 0, 0], torch.where(t >= 0, ep_code + t, torch.zeros_like(t).float()))
        assert torch.equal(s["burn_reset"][:, k, 0], t == 0)
    assert (first < 0).any() and (first > 0).any()


def test_burn_in_loss_equals_running_the_network_through_prefix_and_trace():
    net = RecurrentQNetwork(2, 3, 4)
    loss = HystereticDQNLoss(net, 0.9, 0.5)
    b, burn, tau = 5, 3, 2
    prefix, obs = torch.randn(b, burn, 2, 3), torch.randn(b, tau + 1, 2, 3)
    stored = torch.randn(b, 2, 2 * net.hidden)
    reset = torch.zeros(b, burn, 2, dtype=torch.bool)
    reset[0, 1] = True  # one trace whose episode starts inside the prefix
    q, _ = loss._online_and_target_q(obs, (prefix, stored, reset))
    h, c = stored.chunk(2, -1)
    full, _ = net(torch.cat([prefix, obs], 1), (h, c), torch.cat([reset, torch.zeros(b, tau + 1, 2, dtype=torch.bool)],
                                                                  1))
    assert torch.allclose(q, full[:, burn:], atol=1e-6)
    zero_start, _ = loss._online_and_target_q(obs)
    assert not torch.allclose(q, zero_start)


def test_dec_hdrqn_trains_with_burn_in(tmp_path):

    algo = {"name": "dec_hdrqn", "num_envs": 4, "batch_size": 8, "buffer_episodes": 16, "warmup_episodes": 2,
            "updates_per_frame": 0.1, "burn_in": 3}
    summary = run_experiment(validate(smoke_config({"name": "mast", "grid": 3}, algo, frames=600)), tmp_path).summary
    assert summary["status"] == "completed"

    assert read_metrics(tmp_path / "metrics.csv")[-1]["updates"] > 0


@pytest.mark.parametrize("share_params", [False, True])
def test_written_out_backward_matches_finite_differences(share_params):
    """The network's hand-written backward pass (parameters and initial state, with resets) against gradcheck."""
    torch.manual_seed(0)
    net = RecurrentQNetwork(2, 3, 4, share_params=share_params, hidden=(4, 5, 3, 4)).double()
    obs = torch.randn(3, 4, 2, 3, dtype=torch.double)
    reset = torch.zeros(3, 4, 2, dtype=torch.bool)
    reset[0, 2, 1] = reset[2, 1, 0] = reset[1, 0, 0] = True
    flat = net.flat.detach().clone().requires_grad_()
    h, c = (torch.randn(3, 2, 3, dtype=torch.double, requires_grad=True) for _ in range(2))

    def run(flat, h, c):
        q, (h_out, c_out) = net(obs, (h, c), reset, weights={"flat": flat})
        return q, h_out, c_out

    assert torch.autograd.gradcheck(run, (flat, h, c))
    assert torch.autograd.gradcheck(lambda f: net(obs, weights={"flat": f})[0], (flat,))
    with torch.no_grad():
        assert torch.allclose(run(flat, h, c)[0], net(obs, (h, c), reset)[0])  # the no-gradient path agrees


@pytest.mark.parametrize("share_params", [False, True])
def test_constant_rows_match_separate_calls_and_get_no_gradient(share_params):
    """The target network evaluated as ``constant`` rows of the same call: its Q-values equal a call of its own, the
    online outputs and gradients equal a call without it, and the hand-written backward still matches gradcheck."""
    torch.manual_seed(0)
    net = RecurrentQNetwork(2, 3, 4, share_params=share_params, hidden=(4, 5, 3, 4)).double()
    obs = torch.randn(5, 4, 2, 3, dtype=torch.double)
    reset = torch.zeros(5, 4, 2, dtype=torch.bool)
    reset[1, 2, 0] = reset[3, 1, 1] = True
    state = tuple(torch.randn(5, 4, 3, dtype=torch.double) for _ in range(2))  # online and constant agents
    constant = {"flat": (torch.randn_like(net.flat) * 0.3).requires_grad_()}

    def online_grad(with_constant):
        flat = net.flat.detach().clone().requires_grad_()
        if with_constant:
            q, _ = net(obs, state, reset, weights={"flat": flat}, constant=constant)
            q = q[:, :, :2]
        else:
            q, _ = net(obs, tuple(s[:, :2] for s in state), reset, weights={"flat": flat})
        (q**2).sum().backward()
        return q.detach(), flat.grad

    q_both, (h_both, _) = net(obs, state, reset, constant=constant)
    q_const, (h_const, _) = net(obs, tuple(s[:, 2:] for s in state), reset, weights=constant)
    assert torch.allclose(q_both[:, :, 2:], q_const) and torch.allclose(h_both[:, 2:], h_const)
    (q_alone, g_alone), (q_with, g_with) = online_grad(False), online_grad(True)
    assert torch.allclose(q_alone, q_with) and torch.allclose(g_alone, g_with)
    assert constant["flat"].grad is None
    flat = net.flat.detach().clone().requires_grad_()
    h, c = (s.clone().requires_grad_() for s in state)
    assert torch.autograd.gradcheck(
        lambda f, h, c: net(obs, (h, c), reset, weights={"flat": f}, constant=constant)[0][:, :, :2], (flat, h, c))


def _grads_of(net, obs, state, reset, constant, flat):
    q, (h, c) = net(obs, state, reset, weights={"flat": flat}, constant=constant)
    n = obs.shape[2]
    weights = [torch.randn(q[:, :, :n].shape, generator=torch.Generator().manual_seed(1), dtype=q.dtype),
               torch.randn(h[:, :n].shape, generator=torch.Generator().manual_seed(2), dtype=h.dtype)]
    out = (q[:, :, :n] * weights[0]).sum() + (h[:, :n] * weights[1]).sum() + c[:, :n].sum()
    inputs = [flat, *(s for s in state if s.requires_grad)]
    return q.detach(), h.detach(), torch.autograd.grad(out, inputs)


@pytest.mark.parametrize("share_params", [False, True])
@pytest.mark.parametrize("with_constant", [False, True])
def test_autograd_path_of_the_network_matches_the_written_out_backward(share_params, with_constant):
    """backward=autograd runs the same network: equal Q-values, states and gradients (parameters, initial state)."""
    torch.manual_seed(0)
    written = RecurrentQNetwork(2, 3, 4, share_params=share_params, hidden=(4, 5, 3, 4)).double()
    plain = RecurrentQNetwork(2, 3, 4, share_params=share_params, hidden=(4, 5, 3, 4), backward="autograd").double()
    plain.load_state_dict(written.state_dict())
    obs = torch.randn(5, 4, 2, 3, dtype=torch.double)
    reset = torch.zeros(5, 4, 2, dtype=torch.bool)
    reset[1, 2, 0] = reset[3, 1, 1] = True
    agents = 4 if with_constant else 2
    state = tuple(torch.randn(5, agents, 3, dtype=torch.double, requires_grad=True) for _ in range(2))
    constant = {"flat": torch.randn_like(written.flat) * 0.3} if with_constant else None
    results = [_grads_of(net, obs, state, reset, constant, net.flat.detach().clone().requires_grad_())
               for net in (written, plain)]
    (q_w, h_w, g_w), (q_a, h_a, g_a) = results
    assert torch.allclose(q_w, q_a) and torch.allclose(h_w, h_a)
    for a, b in zip(g_w, g_a, strict=True):
        assert torch.allclose(a, b, atol=1e-10)


def test_autograd_path_of_the_loss_matches_the_written_out_gradient():
    from algorithms.recurrent.hysteretic_loss import _HystereticTD, hysteretic_td

    torch.manual_seed(0)
    q = torch.randn(6, 4, 2, 3, dtype=torch.double, requires_grad=True)
    target, mask = torch.randn(6, 3, 2, dtype=torch.double), (torch.rand(6, 3, 2) > 0.3).double()
    action = torch.randint(0, 3, (6, 3, 2))
    (l_w, t_w, d_w), (l_a, t_a, d_a) = _HystereticTD.apply(q, target, action, mask, 0.3), \
        hysteretic_td(q, target, action, mask, 0.3)
    assert torch.allclose(l_w, l_a) and torch.equal(t_w, t_a) and torch.equal(d_w, d_a)
    (g_w,), (g_a,) = torch.autograd.grad(l_w, q), torch.autograd.grad(l_a, q)
    assert torch.allclose(g_w, g_a)


def test_both_backward_paths_train_dec_hdrqn_to_the_same_parameters():
    """A few dozen gradient steps on the same transitions: the two paths end at the same parameters."""
    env = {"name": "mast", "grid": 3}
    algos = []
    for backward in ("written", "autograd"):
        exp = validate(smoke_config(env, {"name": "dec_hdrqn", "num_envs": 4, "batch_size": 8, "buffer_episodes": 16,
                                          "warmup_episodes": 2, "updates_per_frame": 0.5, "backward": backward}))
        torch.manual_seed(0)
        algos.append(exp.algorithm(exp.algo, exp.info, "cpu", 0))
    losses = [algo.training.loss for algo in algos]
    assert algos[1].core.net.backward == "autograd" and losses[1].td_loss is not losses[0].td_loss
    env_ = make_env(env, num_envs=4, seed=0)
    td = env_.reset()
    updates = 0
    while updates < 40:
        out, td = env_.step_and_maybe_reset(algos[0].act(td, explore=True))
        for algo in algos:
            algo.learn(out.clone())
        updates = algos[0].training.updates[0]
    assert algos[1].training.updates[0] == updates
    assert torch.allclose(algos[0].core.net.flat, algos[1].core.net.flat, atol=1e-5)
    assert not torch.allclose(algos[0].core.net.flat, losses[1].target_value_network_params["flat"])  # it learned


def test_backward_autograd_acts_and_learns_through_forward_autograd(monkeypatch):
    """With backward=autograd the one function to edit serves every pass: acting (no gradient) and learning."""
    import algorithms.recurrent.network as network

    calls = []
    real = network.forward_autograd

    def spy(*args, **kwargs):
        calls.append(torch.is_grad_enabled())
        return real(*args, **kwargs)

    monkeypatch.setattr(network, "forward_autograd", spy)
    for backward in ("written", "autograd"):
        calls.clear()
        exp = validate(smoke_config({"name": "mast", "grid": 3}, {
            "name": "dec_hdrqn", "num_envs": 4, "batch_size": 8, "buffer_episodes": 16, "warmup_episodes": 2,
            "updates_per_frame": 0.5, "backward": backward}))
        algo = exp.algorithm(exp.algo, exp.info, "cpu", 0)
        env = make_env(exp.env, num_envs=4, seed=0)
        td = env.reset()
        while algo.training.updates[0] == 0:
            out, td = env.step_and_maybe_reset(algo.act(td, explore=True))
            algo.learn(out)
        assert (False in calls, True in calls) == ((True, True) if backward == "autograd" else (False, False))


SMALL = {"num_envs": 4, "batch_size": 8, "buffer_episodes": 16, "warmup_episodes": 2, "updates_per_frame": 0.1}


def test_the_beta_schedule_reaches_the_loss_in_training(tmp_path, monkeypatch):
    """β annealed from 0.2 to 1.0 over the run: every gradient step's loss uses the scheduled β of its frame."""
    seen, forward = [], HystereticDQNLoss.forward

    def spy(self, batch):
        seen.append(float(torch.as_tensor(self.beta).max()))
        return forward(self, batch)

    monkeypatch.setattr(HystereticDQNLoss, "forward", spy)
    algo = {"name": "dec_hdrqn", **SMALL, "beta": 0.2, "beta_end": 1.0, "beta_frames": 800}
    run_experiment(validate(smoke_config({"name": "mast", "grid": 3}, algo, frames=800, eval_every=400)), tmp_path)
    assert len(seen) > 20
    assert seen == sorted(seen) and seen[0] < 0.35 and seen[-1] > 0.9


@pytest.mark.parametrize("concurrent", [True, False])
def test_concurrent_flag_decides_the_agents_samples_in_training(concurrent, tmp_path, monkeypatch):
    """Inside real gradient steps, concurrent CERT sampling gives every agent the same (episode, t) per trace;
    ``algo.concurrent=false`` gives each agent its own."""
    drawn, sample = [], CERTBuffer.sample

    def spy(self, *args, **kwargs):
        out = sample(self, *args, **kwargs)
        drawn.append((out["episode"], out["start"]))
        return out

    monkeypatch.setattr(CERTBuffer, "sample", spy)
    algo = {"name": "dec_hdrqn", **SMALL, "concurrent": concurrent}
    run_experiment(validate(smoke_config({"name": "mast", "grid": 3}, algo, frames=400)), tmp_path)
    assert drawn
    same = torch.cat([((e[:, 0] == e[:, 1]) & (s[:, 0] == s[:, 1])).float() for e, s in drawn])
    if concurrent:
        assert same.all()
    else:
        assert same.mean() < 0.5
