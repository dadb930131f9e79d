"""MADDPG and its CPT variants, with every agent of every seed in one stacked network.

Variants (cumulative, as in the paper):

* ``maddpg``: centralised critics ``Q_i(x, a_1..a_N)``, decentralised actors ``mu_i(o_i)``;
* ``cpt`` (Eq. 8-9): the actor loss of agent ``i`` is ``-exp(nu * Phi_i) * mean Q_i``, with
  ``Phi_i`` the CPT value of the batch's terminal episode returns (neutral agents: ``Phi = 0``);
* ``observability`` (§5.1): ``cpt`` plus the critic target ``u_i(r_i) + gamma phi_cross(Q'_i)``;
* ``dynamic`` (§5.2): ``observability`` plus adaptive alpha, lambda, gamma+, gamma-.

Shapes: ``S`` seeds, ``N`` agents, ``G = S * N`` stacked networks, ``B`` batch rows. Agents'
observations are zero-padded to a common width ``D`` for the actors (a zero input contributes
nothing, so a padded actor computes exactly what an unpadded one would); the critics see the
concatenation of the agents' true observations and actions.

Fixed-policy agents (``fixed``: agent index -> policy) act by their rule in rollouts and in the
critics' next-action targets; their networks exist (stacking needs them) but their losses are
masked out, so they never change. The fifth variant, ``distributional``, lives in
[`cptmarl.agents.distributional`][cptmarl.agents.distributional].
"""

from __future__ import annotations

import copy
import functools
import sys
import types
from collections.abc import Callable, Mapping, Sequence

import torch

from cptmarl.agents.action_search import SearchDraws, best_candidate, pull_loss, search_candidates
from cptmarl.agents.adaptive import AdaptiveParams
from cptmarl.agents.critic_layout import CriticLayout
from cptmarl.agents.functional_adam import adam_state, init_adam_state
from cptmarl.agents.networks import StackedMLP, own_action_mlp, polyak_update
from cptmarl.agents.optimiser_step import optimiser_step
from cptmarl.agents.policy_average import ActionRecord, ActorAveraging
from cptmarl.agents.replay import Batch
from cptmarl.agents.risk import RiskProfiles, actor_scale, cpt_target, terminal_cpt_value
from cptmarl.agents.spec import LearnerSpec
from cptmarl.errors import TrainingError

VARIANTS = ("maddpg", "cpt", "observability", "dynamic", "distributional")

#: A fixed policy: padded observations ``[..., D]`` -> padded actions ``[..., A]`` in [-1, 1].
FixedPolicy = Callable[[torch.Tensor], torch.Tensor]


def _joint_index(dims: Sequence[int], padded: int, device) -> torch.Tensor | None:
    """Indices that pick the true entries out of ``[N * padded]``; None if nothing is padded."""
    if all(d == padded for d in dims):
        return None
    idx = [i * padded + k for i, d in enumerate(dims) for k in range(d)]
    return torch.tensor(idx, dtype=torch.long, device=device)


class CPTMADDPG(ActorAveraging):
    """The learner. ``act`` for rollouts, ``update`` for one gradient step of every network.

    Args:
        spec: sizes and hyperparameters.
        profiles: stacked risk profiles (see [`cptmarl.agents.risk`][cptmarl.agents.risk]).
        generators: one CPU generator per seed for weight initialisation.
        fixed: agent index -> fixed policy, for agents that follow a rule and never learn.
    """

    variants = ("maddpg", "cpt", "observability", "dynamic")

    def _critic_shape(self) -> tuple[int, int]:
        """Input and output width of each critic: Q_i(x, a_1..a_N), one number."""
        return sum(self.spec.obs_dims) + sum(self.spec.action_dims), 1

    def _sees_everyone(self) -> bool:
        """Whether the variant's critic sees every agent (MADDPG's: always)."""
        return True

    def _network_agents(self) -> list[int]:
        """Agents that own an actor and a critic. Here every agent: the update's formulas run
        over all ``N`` agents, and fixed agents' losses are masked out instead."""
        return list(range(self.N))

    def __init__(
        self,
        spec: LearnerSpec,
        profiles: RiskProfiles,
        generators: Sequence[torch.Generator],
        device: torch.device | str = "cpu",
        fixed: Mapping[int, FixedPolicy] | None = None,
    ) -> None:
        if spec.variant not in self.variants:
            raise ValueError(f"unknown variant {spec.variant!r}; choose one of {self.variants}")
        self.spec, self.profiles, self.device = spec, profiles, torch.device(device)
        S, N = spec.n_seeds, spec.n_agents
        self.S, self.N = S, N
        self.D, self.A = max(spec.obs_dims), max(spec.action_dims)
        self.obs_index = _joint_index(spec.obs_dims, self.D, self.device)
        self.act_index = _joint_index(spec.action_dims, self.A, self.device)
        self.fixed = dict(fixed or {})
        if any(not 0 <= i < N for i in self.fixed):
            raise ValueError(f"fixed-policy agents {sorted(self.fixed)} outside 0..{N - 1}")
        owners = self._network_agents()
        # Which agents' rows the stacked networks hold (None: all of them, in order).
        self.net_index = (
            None
            if owners == list(range(N))
            else torch.tensor(owners, dtype=torch.long, device=self.device)
        )
        self.G = S * len(owners)  # stacked networks
        # [S, N] float: 1 for agents that learn (losses of fixed agents are masked out).
        learns = torch.ones(S, N, device=self.device)
        learns[:, list(self.fixed)] = 0.0
        self.learns = learns if self.fixed else None
        critic_in, critic_out = self._critic_shape()
        critic_groups = self.G
        #: a scaling critic layout (None: the variant's own critics)
        self.layout: CriticLayout | None = None
        if spec.critic_layout != "default":
            self.layout = CriticLayout(
                spec.critic_layout,
                owners,
                spec.obs_dims,
                spec.action_dims,
                self._sees_everyone(),
                self.device,
            )
            critic_in, critic_groups = self.layout.width, self.layout.groups(S)
        # Initialise per seed: the actors of all agents, then their critics, from that seed's
        # generator, so a seed's start does not depend on the seeds stacked beside it.
        self.actor = StackedMLP(self.G, self.D, spec.hidden, self.A, True, generators, device)
        self.critic = StackedMLP(
            critic_groups, critic_in, spec.hidden, critic_out, False, generators, device
        )
        self.target_actor = StackedMLP(self.G, self.D, spec.hidden, self.A, True, None, device)
        self.target_critic = StackedMLP(
            critic_groups, critic_in, spec.hidden, critic_out, False, None, device
        )
        self.target_actor.load_state_dict(self.actor.state_dict())
        self.target_critic.load_state_dict(self.critic.state_dict())
        for p in (*self.target_actor.parameters(), *self.target_critic.parameters()):
            p.requires_grad_(False)
        # fused: one kernel per network's step (205 aten ops per maddpg update instead of 309);
        # on this 2-core CPU its time is within noise of the for-loop Adam (-7% to +12% over
        # three runs, benchmarks/results/learner.md); the same Adam, up to float rounding
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=spec.lr_actor, fused=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=spec.lr_critic, fused=True)
        # Action-slot masks: which padded action entries are real, [N, A].
        self.action_mask = torch.zeros(N, self.A, device=self.device)
        for i, a in enumerate(spec.action_dims):
            self.action_mask[i, :a] = 1.0
        # The central critic's first-layer rows of its agent's own action (the joint input is
        # everyone's observations, then everyone's actions), [G, A], for own_action_mlp; padded
        # entries repeat the agent's last real row (their change is always 0).
        start = sum(spec.obs_dims)
        rows = []
        for i, a in enumerate(spec.action_dims):
            first = start + sum(spec.action_dims[:i])
            rows.append([first + min(k, a - 1) for k in range(self.A)])
        owned = torch.tensor([rows[i] for i in owners], dtype=torch.long, device=self.device)
        self.own_rows = owned.repeat(S, 1)
        # Uniform average of the actors' weights over the iterations it was given (see
        # add_to_average); None until the first.
        self.average_actor: StackedMLP | None = None
        self.n_averaged = 0
        # The actors' actions on each averaged iteration's observations (add_to_average with
        # obs), and the network fitted to them (policy_actor), None until asked for.
        self.action_record = ActionRecord()
        self._fitted_average: StackedMLP | None = None
        self._compiled_once = False  # spec.compile: the first update has compiled
        self._compile_failed = False  # spec.compile_fallback: it failed, updates are eager
        self.adaptive: AdaptiveParams | None = None
        if spec.variant == "dynamic":
            self.adaptive = AdaptiveParams(profiles.params, profiles.is_cpt).to(self.device)
            self.adaptive_opt = torch.optim.SGD(self.adaptive.parameters(), lr=spec.adaptive_lr)

    # ----------------------------------------------------------------------------- acting
    @torch.no_grad()
    def act(
        self,
        obs: torch.Tensor,
        sigma: float = 0.0,
        generators: Sequence[torch.Generator] = (),
        uniform: float = 0.0,
    ) -> torch.Tensor:
        """Actions ``[S, N, E, A]`` in [-1, 1] for padded observations ``[S, N, E, D]``.

        With ``sigma > 0`` adds Gaussian noise drawn from ``generators[s]`` for seed ``s``;
        then, with ``uniform > 0``, replaces each agent's action in each env by one drawn
        uniformly from [-1, 1] with that probability (from the same generators).
        """
        S, N, E, _ = obs.shape
        a = self._actor_actions(self.actor, obs)
        if sigma > 0:
            noise = torch.stack(
                [torch.randn(N, E, self.A, generator=g, device=self.device) for g in generators]
            )
            a = (a + sigma * noise).clamp(-1.0, 1.0)
        if uniform > 0:
            draws = torch.stack(
                [torch.rand(N, E, 1 + self.A, generator=g, device=self.device) for g in generators]
            )
            a = torch.where(draws[..., :1] < uniform, draws[..., 1:] * 2.0 - 1.0, a)
        return self._with_fixed(a * self.action_mask.view(1, N, 1, self.A), obs)

    def _with_fixed(self, actions: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        """Replace fixed agents' actions: actions ``[S, N, E, A]``, obs ``[S, N, E, D]``."""
        if not self.fixed:
            return actions
        actions = actions.clone()
        for i, policy in self.fixed.items():
            actions[:, i] = policy(obs[:, i]).to(actions.dtype)
        return actions

    def _policy(
        self, actor: StackedMLP, obs: torch.Tensor, pre: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Noise-free actions ``[S, N, B, A]`` of ``actor`` (fixed agents: their rule) for
        padded per-agent observations ``[S, N, B, D]``; ``pre``: the actor's pre-tanh outputs
        ``[G, B, A]`` for these observations, when already computed."""
        a = self._actor_actions(actor, obs, pre) * self.action_mask.view(1, self.N, 1, self.A)
        return self._with_fixed(a, obs)

    def _actor_actions(
        self, actor: StackedMLP, obs: torch.Tensor, pre: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Raw outputs ``[S, N, B, A]`` of ``actor`` for padded observations ``[S, N, B, D]``
        (zero rows for agents without networks)."""
        S, N, B, _ = obs.shape
        idx = self.net_index
        if pre is None:
            x = obs if idx is None else obs.index_select(1, idx)
            pre = actor.pre_activation(x.reshape(self.G, B, self.D))
        a = torch.tanh(pre).view(S, -1, B, self.A)
        if idx is None:
            return a
        return a.new_zeros(S, N, B, self.A).index_copy(1, idx, a)

    def _masked(self, loss: torch.Tensor) -> torch.Tensor:
        """``[S, N]`` per-agent losses with fixed agents' entries zeroed (no gradient)."""
        return loss if self.learns is None else loss * self.learns

    # ----------------------------------------------------------------------------- learning
    def _joint(self, per_agent: torch.Tensor, index: torch.Tensor | None) -> torch.Tensor:
        """``[..., N, K]`` padded per-agent entries -> ``[..., sum of true sizes]``."""
        flat = per_agent.flatten(-2)
        return flat if index is None else flat.index_select(-1, index)

    def _critic_input(self, x: torch.Tensor, a_joint: torch.Tensor) -> torch.Tensor:
        """Every critic's input ``[G, B, Dx + Ax]``: x ``[S, B, Dx]`` (shared) or
        ``[S, N, B, Dx]``; a_joint likewise."""
        S, N = self.S, self.N
        if x.dim() == 3:
            x = x.unsqueeze(1).expand(S, N, *x.shape[1:])
        if a_joint.dim() == 3:
            a_joint = a_joint.unsqueeze(1).expand(S, N, *a_joint.shape[1:])
        inp = torch.cat([x, a_joint], dim=-1)
        return inp.reshape(self.G, inp.shape[2], -1)

    def _critic_values(self, critic: StackedMLP, x: torch.Tensor, a_joint: torch.Tensor):
        """Q of every agent ``[S, N, B]`` (see ``_critic_input``)."""
        inp = self._critic_input(x, a_joint)
        return critic(inp).view(self.S, self.N, inp.shape[1], -1).squeeze(-1)

    def _own_action_values(
        self, critic, inp: torch.Tensor, own: torch.Tensor, taken: torch.Tensor, repeats: int = 1
    ) -> torch.Tensor:
        """Q of every agent ``[S, N, B * repeats]`` at ``inp`` (``_critic_input`` with the
        actions taken) with each agent's own action ``taken`` ``[S, N, B, A]`` replaced by
        ``own`` ``[S, N, B * repeats, A]`` (row ``b * repeats + k`` replaces row ``b``'s):
        [`own_action_mlp`][cptmarl.agents.networks.own_action_mlp]."""
        S, N, A = self.S, self.N, self.A
        if repeats > 1:
            taken = taken.repeat_interleave(repeats, dim=2)
        change = (own - taken) * self.action_mask.view(1, N, 1, A)
        change = change.reshape(self.G, -1, A)
        q = own_action_mlp(critic.weights, critic.biases, inp, self.own_rows, change, repeats)
        return q.view(S, N, -1)

    @torch.no_grad()
    def _next_values(self, batch: Batch) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Rewards ``[S, N, B]``, not-terminated ``[S, 1, B]`` and ``Q'_i(x', mu'(o'))``
        ``[S, N, B]`` from the target networks (zeros without ``spec.bootstrap``: every row
        terminated, so a target multiplies them by 0 and they are not computed)."""
        rewards = batch.rewards.transpose(1, 2)
        not_done = (~batch.terminated).to(rewards.dtype).unsqueeze(1)
        if not self.spec.bootstrap:
            return rewards, not_done, torch.zeros_like(rewards)
        if self.layout is not None:
            a_next = self._policy(self.target_actor, batch.next_obs.transpose(1, 2))
            q = self.layout.values(
                self.target_critic, batch.next_obs, a_next, a_next.transpose(1, 2)
            )
            return rewards, not_done, q.squeeze(-1)
        a_next = self._policy(self.target_actor, batch.next_obs.transpose(1, 2)).transpose(1, 2)
        a_next = self._joint(a_next, self.act_index)
        x_next = self._joint(batch.next_obs, self.obs_index)
        q_next = self._critic_values(self.target_critic, x_next, a_next)
        return rewards, not_done, q_next

    def current_params(self):
        """The CPT parameters in force (the adaptive ones for the dynamic variant)."""
        if self.adaptive is not None:
            with torch.no_grad():
                return self.adaptive.params()
        return self.profiles.params

    def update(
        self, batch: Batch, train_actor: bool = True, search: SearchDraws | None = None
    ) -> dict[str, torch.Tensor]:
        """One critic step, one actor step (unless ``train_actor`` is False) and a Polyak
        update for every agent of every seed.

        ``search``: the random draws of the critic-guided action search
        (``cptmarl.agents.action_search.draw_search``) when
        ``spec.action_search`` is on; None skips it.

        Returns device tensors (no host sync): ``critic_loss``, ``actor_loss``, ``phi``,
        ``scale`` (all ``[S, N]``) and ``clipped`` (scalar count).

        With ``spec.compile`` the same steps run as one ``torch.compile``d graph (gradients by
        ``torch.func``, Adam as tensor arithmetic on the optimisers' state); the first call
        compiles it (seconds), and results agree with the eager path up to float rounding.
        """
        if not self.spec.compile or self._compile_failed:
            return self._update(batch, train_actor, None, search)
        for opt in (self.actor_opt, self.critic_opt):
            init_adam_state(opt)
        adam = {"actor": adam_state(self.actor_opt), "critic": adam_state(self.critic_opt)}
        if self._compiled_once:
            return self._compiled_update(batch, train_actor, adam, search)
        try:  # the first call compiles: where torch.compile cannot work, say so in one line
            out = self._compiled_update(batch, train_actor, adam, search)
        except Exception as exc:  # noqa: BLE001 - inductor raises many types (no C++ compiler...)
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
            cause = f"({type(exc).__name__}: {first})"
            if not self.spec.compile_fallback:
                raise TrainingError(
                    f"compile: true failed while compiling the update {cause}; train with "
                    "compile: false (--no-compile)"
                ) from exc
            # a failed compile has changed nothing: the eager update takes over from here
            print(
                f"compile: auto: compiling the update failed {cause}; training eagerly",
                file=sys.stderr,
            )
            self._compile_failed = True
            return self._update(batch, train_actor, None, search)
        self._compiled_once = True
        return out

    @functools.cached_property
    def _compiled_update(self):
        # Dynamo keeps its compiled graphs on the code object they start from, guarded by the
        # identity of this learner's networks: with one code object for every learner, the
        # ninth compiled learner in a process (a sweep worker, a serial reproduction) would hit
        # its recompile limit, and dead learners' graphs would pile up. So each learner gets a
        # code object of its own (the same bytecode); inductor's cache still shares the kernels.
        method = type(self)._no_grad_update
        own = types.FunctionType(
            method.__code__.replace(), method.__globals__, method.__name__, method.__defaults__
        )
        # cpp_wrapper: the graph's kernels are called from generated C++, not Python (measured
        # in benchmarks/results/learner.md); its first compile takes longer
        return torch.compile(
            types.MethodType(own, self),
            fullgraph=True,
            dynamic=False,
            options={"cpp_wrapper": True},
        )

    def _no_grad_update(
        self, batch: Batch, train_actor: bool, adam: dict, search: SearchDraws | None
    ) -> dict:
        # torch.func.grad inside ignores the outer no_grad; without it AOTAutograd would also
        # build a backward of the whole update with respect to the parameters
        with torch.no_grad():
            return self._update(batch, train_actor, adam, search)

    def _update(
        self, batch: Batch, train_actor: bool, adam: dict | None, search: SearchDraws | None = None
    ) -> dict:
        """[`update`][cptmarl.agents.maddpg.CPTMADDPG.update]'s steps; ``adam``: the optimisers'
        state tensors for the functional path (see ``_step``), None for the eager one."""
        spec, S, N, G = self.spec, self.S, self.N, self.G
        B = batch.obs.shape[1]
        obs_g = batch.obs.transpose(1, 2).reshape(G, B, self.D)
        x = self._joint(batch.obs, self.obs_index)  # [S, B, Dx]
        rewards, not_done, q_next = self._next_values(batch)
        risky_critic = spec.variant in ("observability", "dynamic")
        params = self.current_params()

        # Critic: TD regression on the (possibly CPT-adjusted) target.
        with torch.no_grad():
            if risky_critic:
                target = cpt_target(rewards, q_next, not_done, spec.gamma, self.profiles, params)
            else:
                target = rewards + spec.gamma * not_done * q_next
        a_joint = self._joint(batch.actions, self.act_index)

        layout = self.layout
        actions_own = batch.actions.transpose(1, 2)  # [S, N, B, A]
        inp = self._critic_input(x, a_joint) if layout is None else None  # [G, B, W]

        def critic_objective(critic):
            if layout is None:
                q = critic(inp).view(S, N, B)
            else:
                q = layout.values(critic, batch.obs, actions_own, batch.actions).squeeze(-1)
            loss = self._masked((q - target).pow(2).mean(-1))  # [S, N]
            return loss, loss

        critic_loss = self._step(self.critic, self.critic_opt, critic_objective, adam, "critic")

        # Actor: agent i's own action replaced by mu_i(o_i), the others' taken from the batch.
        if spec.variant == "maddpg":
            phi = torch.zeros(S, N, device=self.device)
        else:
            with torch.no_grad():
                phi = terminal_cpt_value(
                    batch.episode_return,
                    batch.episode_end,
                    params,
                    self.profiles.is_cpt,
                    spec.min_terminal,
                )
        scale, clipped = actor_scale(phi, spec.nu, spec.exp_clip)
        # the critic-only warm-up takes no actor step: nothing to search for
        searching = search is not None and train_actor
        target_rows = self._search_targets(batch, search) if searching else None

        def actor_objective(actor):
            pre = actor.pre_activation(obs_g)
            mu = torch.tanh(pre).view(S, N, B, self.A).transpose(1, 2) * self.action_mask
            # gradients are taken for the actor's weights only (see _step), not the critic's
            if layout is not None:  # own action mu_i, the others' from the batch
                own = mu.transpose(1, 2)
                q_pi = layout.values(self.critic, batch.obs, own, batch.actions).squeeze(-1)
            else:  # the same Q as at the mixed joint action, without its input's gradient
                q_pi = self._own_action_values(self.critic, inp, mu.transpose(1, 2), actions_own)
            loss = -(scale * q_pi.mean(-1)) + self._saturation(pre)  # [S, N]
            if target_rows is not None:
                rows = mu.transpose(1, 2)[:, :, : search.rows]  # [S, N, R, A]
                loss = loss + spec.action_search_weight * pull_loss(rows, *target_rows)
            loss = self._masked(loss)
            return loss, loss

        # train_actor False: the critic's warm-up, the loss is logged, not used
        actor_loss = self._step(
            self.actor, self.actor_opt, actor_objective, adam, "actor", train_actor
        )
        self._track_targets()
        return {
            "critic_loss": critic_loss.detach(),
            "actor_loss": actor_loss.detach(),
            "phi": phi,
            "scale": scale,
            "clipped": clipped,
        }

    @torch.no_grad()
    def _search_targets(
        self, batch: Batch, search: SearchDraws
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The action search on the first ``R`` rows of ``batch``: each agent's best candidate
        ``[S, N, R, A]`` by its critic and its gain ``[S, N, R]`` over the actor's action (see
        [`cptmarl.agents.action_search`][cptmarl.agents.action_search])."""
        S, N, R, A = self.S, self.N, search.rows, self.A
        obs = batch.obs[:, :R].transpose(1, 2)  # [S, N, R, D]
        mu = self._actor_actions(self.actor, obs) * self.action_mask.view(1, N, 1, A)
        cands = search_candidates(mu, search, self.spec.action_search_sigma)
        cands = cands * self.action_mask.view(1, N, 1, 1, A)
        K = cands.shape[-2]
        own = cands.reshape(S, N, R * K, A)
        if self.layout is not None:
            obs_k = batch.obs[:, :R].repeat_interleave(K, dim=1)  # [S, R*K, N, D]
            actions_k = batch.actions[:, :R].repeat_interleave(K, dim=1)  # [S, R*K, N, A]
            q = self.layout.values(self.critic, obs_k, own, actions_k).squeeze(-1)
        else:  # the K candidates of a row share the product of its observations
            actions = batch.actions[:, :R]
            inp = self._critic_input(
                self._joint(batch.obs[:, :R], self.obs_index), self._joint(actions, self.act_index)
            )
            q = self._own_action_values(self.critic, inp, own, actions.transpose(1, 2), K)
        return best_candidate(cands, q.view(S, N, R, K))

    def _step(self, net, opt, objective, adam: dict | None, name: str, step: bool = True):
        """[`optimiser_step`][cptmarl.agents.optimiser_step.optimiser_step] on ``net`` with
        ``adam[name]`` (functional) or ``opt`` (eager, ``adam`` None); returns ``aux``."""
        tensors = None if adam is None else adam[name]
        return optimiser_step(net, opt, objective, tensors, self.spec.grad_clip, step)

    def _saturation(self, pre: torch.Tensor) -> torch.Tensor:
        """Penalty ``mean relu(|pre| - preact_limit)^2`` per network, ``[S, -1]`` (0 when off).

        ``pre``: ``[G, B, A]`` the actors' outputs before their ``tanh``. Why: where the ``tanh``
        saturates its gradient vanishes, so an actor pushed to an end of the action range early
        (by an untrained critic, or by a rival's bids in self-play) cannot come back.
        """
        limit = self.spec.preact_limit
        if limit is None:
            return pre.new_zeros(self.S, pre.shape[0] // self.S)
        return (pre.abs() - limit).relu().square().mean((-2, -1)).view(self.S, -1)

    def _track_targets(self) -> None:
        polyak_update(self.target_actor, self.actor, self.spec.tau)
        polyak_update(self.target_critic, self.critic, self.spec.tau)

    def adapt(self, batch: Batch) -> dict[str, torch.Tensor]:
        """One SGD step of the adaptive parameters on the secondary loss (dynamic variant)."""
        if self.adaptive is None:
            raise RuntimeError("adapt() needs the dynamic variant")
        spec = self.spec
        rewards, not_done, q_next = self._next_values(batch)
        params = self.adaptive.params()
        y_cpt = cpt_target(rewards, q_next, not_done, spec.gamma, self.profiles, params)
        y_plain = rewards + spec.gamma * not_done * q_next
        gap = (y_cpt - y_plain).pow(2).mean(-1)  # L_b, [S, N]
        phi = terminal_cpt_value(
            batch.episode_return, batch.episode_end, params, self.profiles.is_cpt, spec.min_terminal
        )
        loss = self.adaptive.secondary_loss(gap, phi, spec.adaptive_kappa, spec.adaptive_rho)
        self.adaptive_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.adaptive_opt.step()
        return {"bellman_gap": gap.detach(), "adaptive_loss": loss.detach()}

    # ----------------------------------------------------------------------------- state
    def state_dict(self) -> dict:
        state = {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "target_actor": self.target_actor.state_dict(),
            "target_critic": self.target_critic.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
        }
        if self.adaptive is not None:
            state["adaptive"] = self.adaptive.state_dict()
            state["adaptive_opt"] = self.adaptive_opt.state_dict()
        if self.average_actor is not None:
            state["average_actor"] = self.average_actor.state_dict()
            state["n_averaged"] = self.n_averaged
        if len(self.action_record):
            state["action_record"] = self.action_record.state_dict()
        return state

    def load_state_dict(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.target_actor.load_state_dict(state["target_actor"])
        self.target_critic.load_state_dict(state["target_critic"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        if self.adaptive is not None:
            self.adaptive.load_state_dict(state["adaptive"])
            self.adaptive_opt.load_state_dict(state["adaptive_opt"])
        self.average_actor, self.n_averaged = None, 0
        if "average_actor" in state:
            self.average_actor = copy.deepcopy(self.actor).requires_grad_(False)
            self.average_actor.load_state_dict(state["average_actor"])
            self.n_averaged = int(state["n_averaged"])
        self.action_record = ActionRecord()
        self._fitted_average = None
        if "action_record" in state:
            self.action_record.load_state_dict(state["action_record"], self.device)
