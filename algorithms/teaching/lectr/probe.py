"""What LeCTR's advising policies read (``python experiments/evaluate.py <lectr run> --probe``): their request and
advice probabilities over a grid of meta-observations, per (student, teacher) pair.

Every student observation o_S of a discrete domain (its one-hot cells) is combined with ``draws`` random value
vectors Q_S, Q_T ~ U[0, 1)^A. Per pair:

* ``request`` — mean probability that the student requests; ``request_tv_obs`` / ``request_tv_q`` — mean absolute
  change of that probability when only o_S / only Q_S is redrawn (0: the input is ignored);
* ``advise`` — mean probability that the teacher gives advice at all;
* ``follows_q_teacher`` — advice probability on argmax Q_T, given that advice is given (chance 1/A);
* ``follows_permuted`` — the same after the entries of Q_T are shuffled: an adviser that reads Q_T follows the
  shuffled argmax as well, one that encodes a fixed answer falls to chance;
* ``fixed_action`` / ``fixed_share`` — the action with the highest mean advice probability and that mean (near 1:
  a constant answer);
* ``advice_tv_obs`` / ``advice_tv_q_teacher`` — mean total-variation change of the advice distribution when only
  o_S / only Q_T is redrawn;
* one agent informed, the other fresh (the knowledge scenarios): ``teacher_informed_advise`` /
  ``teacher_informed_follows`` — with Q_S = 0 and Q_T random, the probability of advice and its mass on argmax Q_T;
  ``student_informed_advise`` / ``student_informed_follows`` — with Q_T = 0 and Q_S random, the same on argmax Q_S
  (an adviser that relays whichever agent knows follows both).
"""

from __future__ import annotations

import torch

from algorithms.teaching.lectr.policies import AdvisingPolicies

PROBE_KEYS = ("request", "request_tv_obs", "request_tv_q", "advise", "follows_q_teacher", "follows_permuted",
              "fixed_action", "fixed_share", "advice_tv_obs", "advice_tv_q_teacher", "teacher_informed_advise",
              "teacher_informed_follows", "student_informed_advise", "student_informed_follows", "chance")


def _inputs(policies: AdvisingPolicies, obs, q_own, q_teacher):
    """Meta-observations for every pair from obs [N, d], q_own [N, A], q_teacher [N, A] (the same for every agent)."""
    n, P = policies.n, len(policies.pairs)
    return policies.meta_obs(obs.unsqueeze(1).expand(-1, n, -1), q_own.unsqueeze(1).expand(-1, n, -1),
                             q_teacher.unsqueeze(1).expand(-1, P, -1))


@torch.no_grad()
def probe(policies: AdvisingPolicies, n_actions: tuple[int, ...], draws: int = 200, seed: int = 0) -> list[dict]:
    """One row per (student, teacher) pair: the measures of the module docstring."""
    g = torch.Generator().manual_seed(seed)
    d, A = policies.obs_dim, policies.A
    cells = torch.eye(d)
    N = d * draws
    obs = cells.repeat_interleave(draws, 0)
    other_obs = cells[torch.randint(0, d, (N,), generator=g)]
    q_own, q_teacher = torch.rand(N, A, generator=g), torch.rand(N, A, generator=g)
    q_own2, q_teacher2 = torch.rand(N, A, generator=g), torch.rand(N, A, generator=g)
    shuffled = q_teacher.gather(1, torch.argsort(torch.rand(N, A, generator=g), 1))

    def probs(o, qs, qt):
        s, t = policies.logits(*_inputs(policies, o, qs, qt))
        return torch.softmax(s, -1)[..., 1], torch.softmax(t, -1)  # [N, n], [N, P, A+1]

    request, advice = probs(obs, q_own, q_teacher)
    request_obs, advice_obs = probs(other_obs, q_own, q_teacher)
    request_q, _ = probs(obs, q_own2, q_teacher)
    _, advice_qt = probs(obs, q_own, q_teacher2)
    _, advice_perm = probs(obs, q_own, shuffled)
    fresh = torch.zeros_like(q_own)
    _, advice_t_informed = probs(obs, fresh, q_teacher)
    _, advice_s_informed = probs(obs, q_own, fresh)
    tv = lambda a, b: 0.5 * (a - b).abs().sum(-1).mean().item()  # noqa: E731
    rows = []
    for p, (i, j) in enumerate(policies.pairs):
        common = min(n_actions[i], n_actions[j])
        given = advice[:, p, :common]
        cond = given / given.sum(-1, keepdim=True).clamp_min(1e-12)
        perm_given = advice_perm[:, p, :common]
        perm_cond = perm_given / perm_given.sum(-1, keepdim=True).clamp_min(1e-12)
        best = q_teacher[:, :common].argmax(-1, keepdim=True)
        best_perm = shuffled[:, :common].argmax(-1, keepdim=True)
        mean_advice = cond.mean(0)
        informed = {}
        for who, adv, q in (("teacher", advice_t_informed, q_teacher), ("student", advice_s_informed, q_own)):
            give = adv[:, p, :common]
            informed[f"{who}_informed_advise"] = give.sum(-1).mean().item()
            informed[f"{who}_informed_follows"] = (give / give.sum(-1, keepdim=True).clamp_min(1e-12)).gather(
                1, q[:, :common].argmax(-1, keepdim=True)).mean().item()
        rows.append({
            "student": i, "teacher": j,
            "request": request[:, i].mean().item(),
            "request_tv_obs": (request[:, i] - request_obs[:, i]).abs().mean().item(),
            "request_tv_q": (request[:, i] - request_q[:, i]).abs().mean().item(),
            "advise": given.sum(-1).mean().item(),
            "follows_q_teacher": cond.gather(1, best).mean().item(),
            "follows_permuted": perm_cond.gather(1, best_perm).mean().item(),
            "fixed_action": int(mean_advice.argmax()), "fixed_share": mean_advice.max().item(),
            "advice_tv_obs": tv(advice[:, p], advice_obs[:, p]),
            "advice_tv_q_teacher": tv(advice[:, p], advice_qt[:, p]), **informed,
            "chance": 1.0 / common,
        })
    return rows


def probe_table(rows: list[dict]) -> str:
    """Markdown table of :func:`probe`'s rows."""
    head = ["pair", *PROBE_KEYS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [f"{r['student']} ← {r['teacher']}"] + [
            str(r[k]) if isinstance(r[k], int) else f"{r[k]:.3f}" for k in PROBE_KEYS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
