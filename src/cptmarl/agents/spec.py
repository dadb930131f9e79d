"""The learner's sizes and hyperparameters (the rest of a run's config is the runner's)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class LearnerSpec:
    """Sizes and hyperparameters the learner needs (the rest of a run's config is the runner's)."""

    n_seeds: int
    obs_dims: tuple[int, ...]
    action_dims: tuple[int, ...]
    variant: str = "maddpg"
    hidden: tuple[int, ...] = (128, 128)
    lr_actor: float = 1e-4
    lr_critic: float = 1e-3
    gamma: float = 0.99
    tau: float = 0.01
    nu: float = 1.0
    min_terminal: int = 2
    exp_clip: float = 10.0
    grad_clip: float | None = None
    adaptive_kappa: float = 1e-3
    adaptive_rho: float = 1e-3
    adaptive_lr: float = 1.0
    #: distributional variant: atoms of each quantile critic, their Huber threshold, and what
    #: the critic sees ("own": the agent's observation and action; "central": all of them).
    n_quantiles: int = 64
    huber_kappa: float = 1.0
    critic_input: str = "own"
    #: "default" (the variant's critic, one per agent), "pooled", "shared" or "shared_pooled"
    #: (see cptmarl.agents.critic_layout)
    critic_layout: str = "default"
    #: how a distributional critic represents a return distribution: "quantile" (M equally
    #: likely atoms) or "mixture" (n_atoms atoms with learned locations and probabilities)
    distribution: str = "quantile"
    n_atoms: int = 8
    mixture_loss: str = "crps"
    #: how a mixture critic's logits become probabilities: "softmax" or "sparsemax" (exact
    #: zeros: a certain outcome can be predicted as certain)
    atom_probs: str = "softmax"
    #: distributional CPT actors value "episode" outcomes (gain so far + discounted return to
    #: go) or the "return_to_go" alone (see TrainConfig.cpt_outcome)
    cpt_outcome: str = "episode"
    #: actors: penalise |pre-tanh output| beyond this (None: off), see TrainConfig
    preact_limit: float | None = None
    #: critic-guided action search (cptmarl.agents.action_search): candidates per searched row
    #: (0: off), rows searched per batch, the spread of the local candidates around the actor's
    #: action, and the weight of the pull toward the best candidate (action units squared)
    action_search: int = 0
    action_search_rows: int = 32
    action_search_sigma: float = 0.1
    action_search_weight: float = 1.0
    #: False for a one-shot env (every transition terminates its episode): critic targets are
    #: the rewards alone and the target networks are not evaluated (their Polyak steps go on)
    bootstrap: bool = True
    #: run each update as one torch.compile'd graph (see CPTMADDPG.update)
    compile: bool = False
    #: where the first compile fails: False, stop with a one-line error; True, say so in one
    #: line on stderr and run every update eagerly (``compile: auto``)
    compile_fallback: bool = False

    @property
    def n_agents(self) -> int:
        return len(self.obs_dims)
