"""LeCTR's options (docs/SPEC.md §3.5): the schema of ``algo=lectr``, run by ``procedure.py``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from algorithms.learners.kinds import LearnerConfig, check_team
from algorithms.teaching.baselines import HEURISTICS
from algorithms.teaching.controls import CONTROLS
from algorithms.teaching.lectr.knowledge import KNOWLEDGE
from algorithms.teaching.lectr.meta_rewards import META_REWARDS
from dectl.schema import ConfigError, check_ranges, param, prob

DEFAULT_COMPARE = ("no_teaching", *CONTROLS, "importance_advising", "q_teaching")
"""No teaching, the controls and the two strongest heuristics of the main job's scenario (C6); where the domain has
no observation indices for Q-teaching's table, the default leaves it out (and says so)."""


@dataclass
class LectrConfig:
    """LeCTR: advising policies learned across sessions of task-level learning (docs/SPEC.md §3.5)."""

    aliases: ClassVar[dict[str, str]] = {"advisors": "advisers"}  # algo.advisors: the earlier spelling, accepted
    name: str = param("lectr", "algorithm name")
    learner: LearnerConfig = param(help="the task-level learners' hyperparameters (ε over 2,000 steps per session: "
                                        "sessions are shorter than a standard run)",
                                   factory=lambda: LearnerConfig(epsilon_frames=2000))
    team: list[str] = param(help="per-agent learner kinds; [] = learner.kind for every agent", factory=list)
    meta_reward: str = param("veg", f"meta-reward: {', '.join(META_REWARDS)} (docs/SPEC.md §3.5)",
                             choices=tuple(META_REWARDS))
    veg_threshold: float = param(0.0, "τ of VEG: a value gain above it counts", ge=0.0)
    jvg_episodes: int = param(1, "greedy rollouts per session and step for JVG", ge=1)
    cost: float = param(0.0, "communication cost c subtracted from the meta-reward per advice", ge=0.0)
    budget: int | None = param(None, "advice each agent may give per session (null = unlimited)", ge=0)
    priority: list[int] | None = param(None, "fixed order in which teammates answer a student (null: i+1, i+2, …)")
    sessions: int = param(32, "meta-training sessions run at once (one batch slot each)", ge=1)
    rounds: int = param(4, "meta-training rounds; each re-initialises every task-level learner", ge=0)
    session_frames: int = param(1500, "steps of one meta-training session", ge=1)
    update_every: int = param(4, "steps between advising-policy updates (each on the meta-transitions since)", ge=1)
    test_sessions: int = param(100, "meta-test sessions (held-out seeds and tasks), for LeCTR and every method of "
                                    "compare (batched: 100 cost about what 10 do)", ge=2)
    test_frames: int = param(3000, "steps of one meta-test session", ge=1)
    eval_every: int = param(250, "meta-test frames between greedy evaluations", ge=1)
    eval_episodes: int = param(10, "greedy evaluation episodes per test session", ge=1)
    hidden: int = param(64, "hidden units of the advising networks", ge=1)
    actor_lr: float = param(3e-4, "learning rate of the advising actors", gt=0.0)
    critic_lr: float = param(1e-3, "learning rate of the centralized critic", gt=0.0)
    meta_gamma: float = param(0.9, "discount γ̃ of the advising level", ge=0.0, lt=1.0)
    entropy: float = param(0.05, "entropy bonus of the advising actors in the first round", ge=0.0)
    entropy_end: float = param(0.01, "entropy bonus from round entropy_rounds on (linear in between)", ge=0.0)
    target_entropy: float = prob(0.5, "in the first round, each actor group keeps at least this fraction of its "
                                      "largest entropy (an extra bonus adapted by dual ascent); the target falls "
                                      "linearly to 0 over entropy_rounds")
    entropy_rounds: int = param(3, "rounds over which the entropy bonus and target move to their end values", ge=0)
    entropy_dual_lr: float = param(0.01, "step of the adapted entropy bonus per update (dual ascent on the target)",
                                   gt=0.0)
    meta_epsilon: float = prob(0.2, "meta-exploration: share of meta-actions drawn uniformly in the first round")
    explore_rounds: int = param(3, "rounds over which meta_epsilon falls linearly to 0", ge=0)
    randomize: bool = param(True, "meta-train and meta-test on the domain's task family: per-session permuted "
                                  "action labels (where the agents share one action space) and mirrored layouts "
                                  "(Hallway, Room), on top of env.family; the held-out tasks are the meta-test's")
    teacher_head: str = param("equivariant", "labels: an MLP from the pair's meta-observation to a logit per action label; "
                                        "equivariant: a shared scorer of each action's own values (advice cannot "
                                        "favour a label, only what the values say of it)",
                              choices=("labels", "equivariant"))
    random_streams: str = param("separate", "shared: the advisers (LeCTR's meta-actions, heuristics, controls) draw "
                                          "from the sessions' generator, as the learners do; separate: from one of "
                                          "their own, so that on the same seeds every method's learners see the "
                                          "same random numbers until advice changes what they do",
                                choices=("shared", "separate"))
    shared_sampling: bool = param(True, "common randomness: each session's advisers draw their random choices "
                                         "(LeCTR's meta-actions; the controls' and heuristics' random advice and "
                                         "tie-breaks) by inverse CDF from one uniform per step for the students and "
                                         "one for the teachers — each actor's marginal unchanged, agreed before "
                                         "execution (algorithms/teaching/draws.py)")
    knowledge: str = param("auto", "what the agents know at a session's start (algorithms/teaching/lectr/"
                                   "knowledge.py): none (fresh learners); informed_peer (one agent per session, the "
                                   "role drawn per session, starts trained on the session's own task); "
                                   "split_knowledge (each agent knows a different random part of its cells); auto: "
                                   "informed_peer where the agents share one task and learn tables (hallway, "
                                   "repeated_game), none elsewhere", choices=KNOWLEDGE)
    informed_level: float = prob(0.5, "share of its visited observations whose pre-trained values an informed "
                                      "agent keeps (of its part, under split_knowledge)")
    informed_frames: int = param(300, "steps of the informed learners' pre-training on each session's own task "
                                      "(every agent playing an optimal action)", ge=1)
    target_tau: float = param(0.01, "Polyak rate of the critic's target copy", gt=0.0, le=1.0)
    actor_gradient: str = param("expected", "expected: each actor ascends Σ_a π(a) A(a) over all its meta-actions "
                                            "(the counterfactual values are computed for each anyway); sampled: "
                                            "COMA's log π(ã) A(ã) of the taken meta-action",
                                choices=("expected", "sampled"))
    normalize_advantages: bool = param(True, "divide each actor group's counterfactual advantages by their standard "
                                             "deviation over the update's batch (the entropy bonus keeps its scale)")
    advisers: str | None = param(None, "a LeCTR run directory whose advisers.pt initialises the advising policies")
    pretrain_agent: int | None = param(None, "transfer: this agent's learner starts every session pre-trained", ge=0)
    pretrain_env: dict = param(help="transfer: env options of the related task it is pre-trained on (e.g. length)",
                               factory=dict)
    pretrain_frames: int = param(3000, "transfer: steps of pre-training (a team without teaching)", ge=1)
    compare: list[str] = param(help="teaching baselines and controls (fixed_advice, teacher_greedy, random_advice) "
                                    "meta-tested on the same seeds, learners and budget (default: no teaching, the "
                                    "controls and the strongest heuristic measured in the main job)",
                               factory=lambda: list(DEFAULT_COMPARE))

    def check(self, prefix: str) -> None:
        check_ranges(self.learner, f"{prefix}.learner")
        check_team(self.team, prefix)
        unknown = [k for k in self.compare if k not in HEURISTICS and k not in CONTROLS]
        if unknown:
            raise ConfigError(f"{prefix}.compare has unknown baselines {unknown} (known: "
                              f"{', '.join([*HEURISTICS, *CONTROLS])}).")
        if "no_teaching" not in self.compare:
            raise ConfigError(f"{prefix}.compare must include no_teaching (the reference of every comparison).")
