"""Distributional CPT-MADDPG: quantile critics, and actors that ascend the CPT value of the
return distribution their critic predicts.

Why: the paper's ``exp(nu * Phi)`` is one scalar per batch that rescales the actor step, and
Adam cancels most of it, so CPT agents learn what neutral ones do. Here each agent ``i`` has a
quantile critic ``Z_i(o, a)`` with ``M`` atoms at the levels ``tau_k = (2k - 1) / (2M)`` (QR-DQN),
trained by quantile-Huber regression on ``r_i + gamma (1 - terminated) Z'_i(o', mu'(o'))`` from
target networks. A CPT agent's actor maximises the CPT value of the ``M`` equally likely atoms —
``cpt_estimate`` over them, i.e. ``u`` applied to the atoms and rank-dependent decision weights
``w(k/M) - w((k-1)/M)`` applied to the quantile levels; a neutral agent maximises their mean.

With ``distribution="mixture"`` the critic instead predicts ``K`` atoms with learned locations
and probabilities, trained on the CRPS
([`mixture_crps`][cptmarl.agents.distributional.mixture_crps]; optionally with unit-mass steps,
[`mixture_unit_mass_surrogate`][cptmarl.agents.distributional.mixture_unit_mass_surrogate]), and the
actor ascends the exact CPT value of those weighted atoms
([`mixture_value`][cptmarl.agents.distributional.mixture_value]). Why both: a quantile atom is a
step function of the action when the return has point masses whose probabilities move with it (a
bid's win probability), and its atom next to a jump of the CDF gets almost no signal; a mixture
moves a probability smoothly instead (docs/learner.md has the measurements).

What the critic sees decides which risk is left for CPT to weigh. ``critic_input="own"`` (the
default) conditions on the agent's own observation and action, so the randomness of the others'
private information and actions stays inside ``Z_i``. ``"central"`` conditions on every
observation and action (MADDPG's critic): in a one-shot auction that makes each outcome certain,
and CPT has nothing to weigh (see docs/learner.md).

Shapes: ``S`` seeds, ``N`` agents, ``B`` batch rows, ``M`` atoms.
"""

from __future__ import annotations

import torch

from cptmarl.agents.action_search import SearchDraws, best_candidate, pull_loss, search_candidates
from cptmarl.agents.maddpg import CPTMADDPG
from cptmarl.agents.networks import own_action_mlp
from cptmarl.agents.replay import Batch
from cptmarl.cpt import CPTParams, cpt_estimate, cpt_value_batched
from cptmarl.cpt.params import NUMERIC_FIELDS
from cptmarl.cpt.sorting import sort_last


def quantile_levels(n_quantiles: int, device: torch.device | str = "cpu") -> torch.Tensor:
    """Midpoint quantile levels ``tau_k = (2k - 1) / (2M)``, ``k = 1..M``; shape ``[M]``."""
    k = torch.arange(n_quantiles, dtype=torch.float32, device=device)
    return (2.0 * k + 1.0) / (2.0 * n_quantiles)


def quantile_huber_loss(
    pred: torch.Tensor, target: torch.Tensor, taus: torch.Tensor, kappa: float = 1.0
) -> torch.Tensor:
    """Quantile-Huber loss of predicted atoms against target atoms (QR-DQN, Dabney et al. 2018).

    Args:
        pred: ``[..., M]`` predicted atoms, atom ``k`` estimating the ``taus[k]`` quantile.
        target: ``[..., M']`` target atoms (equally likely samples of the target distribution);
            no gradient flows into them.
        taus: ``[M]`` quantile levels of ``pred``.
        kappa: Huber threshold (> 0), in return units.

    Returns: ``[...]``: per row, the sum over predicted atoms of the mean over target atoms of
    ``|tau - 1{u < 0}| * huber_kappa(u) / kappa`` with ``u = target - pred``. Differentiable in
    ``pred``.

    Computed in ``O(M log M')`` per row instead of ``O(M M')``. With the targets sorted, the
    target atoms split, for each prediction ``p``, into four runs: ``t < p - kappa`` (linear
    Huber, weight ``1 - tau``), ``p - kappa <= t < p`` (quadratic, ``1 - tau``),
    ``p <= t <= p + kappa`` (quadratic, ``tau``) and ``t > p + kappa`` (linear, ``tau``). Each
    run's loss is a polynomial in ``p`` whose coefficients are its count and the sums of ``t``
    and ``t^2``, which prefix sums give after three ``searchsorted``; together the four are one
    quadratic in ``p``. The runs' bounds are piecewise constant in ``p``, so its derivative is
    the exact gradient ``d loss / d p_k = -mean_j w_kj clamp(t_j - p_k, -kappa, kappa) /
    kappa``, computed with the loss and attached as ``loss + sum_k (p_k - stop_grad(p_k)) *
    grad_k`` (autograd would add a backward pass as long as the forward). Sums are taken in
    float64 so that differences of prefix sums keep float32 accuracy. Compiled updates
    (``torch.compiler.is_compiling()``) use the ``O(M M')`` form instead, which inductor fuses
    (``_pairwise_quantile_huber``); both agree to float rounding.
    """
    kappa = float(kappa)
    if torch.compiler.is_compiling():
        return _pairwise_quantile_huber(pred, target.detach(), taus, kappa)
    with torch.no_grad():
        t = sort_last(target.detach()).contiguous()
        m_t = t.shape[-1]
        t64 = t.double()
        zero = t64.new_zeros((*t.shape[:-1], 1))
        c1 = torch.cat([zero, t64.cumsum(-1)], dim=-1)  # [..., M'+1] prefix sums of t
        c2 = torch.cat([zero, t64.square().cumsum(-1)], dim=-1)  # ... and of t^2
        pc = pred.detach().contiguous()
        i_lo = torch.searchsorted(t, pc - kappa)  # count of t < p - kappa
        i_mid = torch.searchsorted(t, pc)  # count of t < p  (u < 0)
        i_hi = torch.searchsorted(t, pc + kappa, right=True)  # count of t <= p + kappa
        c1_lo, c1_mid, c1_hi = c1.gather(-1, i_lo), c1.gather(-1, i_mid), c1.gather(-1, i_hi)
        c2_lo, c2_mid, c2_hi = c2.gather(-1, i_lo), c2.gather(-1, i_mid), c2.gather(-1, i_hi)
        k_lo, k_mid, k_hi = i_lo.double(), i_mid.double(), i_hi.double()
        n_b, n_c, n_d = k_mid - k_lo, k_hi - k_mid, m_t - k_hi  # n_a is k_lo
        s1_b, s1_c, s1_d = c1_mid - c1_lo, c1_hi - c1_mid, c1[..., -1:] - c1_hi
        above = taus.double()  # each run's weight: 1 - tau below p, tau above: a lerp
        # Twice the four runs' losses summed is one quadratic in each prediction p,
        # quad p^2 - 2 lin p + const, whose coefficients mix the runs below and above p.
        quad = torch.lerp(n_b, n_c, above)
        # below p: s1_b - kappa n_a; above: s1_c + kappa n_d
        lin = torch.lerp(s1_b.sub_(k_lo, alpha=kappa), s1_c.add_(n_d, alpha=kappa), above)
        const = torch.lerp(
            (c2_mid - c2_lo).add_(c1_lo, alpha=-2.0 * kappa).add_(k_lo, alpha=-kappa * kappa),
            (c2_hi - c2_mid).add_(s1_d, alpha=2.0 * kappa).add_(n_d, alpha=-kappa * kappa),
            above,
        )
        p = pc.double()
        quad_p = quad.mul_(p)
        scale = 0.5 / (m_t * kappa)
        loss = ((quad_p - 2.0 * lin).mul_(p).add_(const).sum(-1) * scale).to(pred.dtype)
        grad = (quad_p.sub_(lin).mul_(2.0 * scale)).to(pred.dtype)
    return loss + ((pred - pc) * grad).sum(-1)


def _pairwise_quantile_huber(
    pred: torch.Tensor, target: torch.Tensor, taus: torch.Tensor, kappa: float
) -> torch.Tensor:
    """[`quantile_huber_loss`][cptmarl.agents.distributional.quantile_huber_loss] over all ``M x
    M'`` pairs, for compiled updates, where the sort-based form calls torch's slow CPU sort and
    ``searchsorted``.

    The loss and its gradient ``-mean_j w_kj clamp(u_kj, -kappa, kappa) / kappa`` are two
    reductions of the same pairs, which inductor computes in one loop; returned as
    ``loss + sum_k (p_k - stop_grad(p_k)) * grad_k``, whose value is the loss and whose
    gradient is ``grad``. Autograd through the pairs would take a second loop over them (in
    the casino's compiled update, 64 atoms, the pairs took a third of its time). The Huber term
    and the clamp stay separate expressions: written through one shared product, the loss ran
    faster compiled alone, but inside the update inductor stored that product for all the
    pairs and reduced it in a second loop (docs/learner.md).
    """
    p = pred.detach()
    u = target.unsqueeze(-2) - p.unsqueeze(-1)  # [..., M, M']
    a = u.abs()
    huber = torch.where(a <= kappa, 0.5 * u.square(), kappa * (a - 0.5 * kappa))
    weight = (taus.unsqueeze(-1) - (u < 0).to(u.dtype)).abs()
    loss = (weight * huber).mean(-1)  # [..., M]
    grad = -(weight * u.clamp(-kappa, kappa)).mean(-1)
    return (loss + (pred - p) * grad).sum(-1) / kappa


def atom_probs(logits: torch.Tensor, kind: str = "softmax") -> torch.Tensor:
    """A mixture critic's atom probabilities ``[..., K]`` from its logits: their softmax over the
    last dim, their ``sparsemax`` or their ``entmax15`` (``kind``).

    Written out because torch's CPU softmax over a short last dim (K = 8) costs about 3x these
    three kernels, and an update takes three. The subtracted max is a constant to autograd:
    the softmax does not depend on it, so its true gradient through the max is zero.
    """
    if kind == "sparsemax":
        return sparsemax(logits)
    if kind == "entmax15":
        return entmax15(logits)
    e = (logits - logits.detach().amax(-1, keepdim=True)).exp()
    return e / e.sum(-1, keepdim=True)


def sparsemax(z: torch.Tensor) -> torch.Tensor:
    """The Euclidean projection of ``z`` ``[..., K]`` onto the probability simplex (Martins &
    Astudillo, 2016): ``max(z - tau, 0)`` with ``tau`` such that the result sums to 1.

    Why, for a mixture critic: a softmax probability is never 0, and reaching near 0 takes a
    logit far below the others, which a network moves only smoothly with its input. A certain
    outcome (a bid that always wins) is then predicted with a few percent of loss left on it,
    and CPT's weighting, steepest near certainty, punishes exactly that. Sparsemax gives exact
    zeros, piecewise linearly in the logits, so the critic can say "certain" where the data are,
    and its gradient still reaches every atom in the support.
    """
    zs = z.sort(-1, descending=True).values
    k = torch.arange(1, z.shape[-1] + 1, device=z.device, dtype=z.dtype)
    cumulative = zs.cumsum(-1)
    support = (1 + k * zs > cumulative).sum(-1, keepdim=True)  # the largest such k, >= 1
    tau = (cumulative.gather(-1, support - 1) - 1) / support
    return (z - tau).clamp(min=0)


def entmax15(z: torch.Tensor) -> torch.Tensor:
    """1.5-entmax of ``z`` ``[..., K]`` (Peters, Niculae and Martins, 2019): ``max(z - tau, 0)**2``
    with ``tau`` such that the result sums to 1.

    Between the softmax and [`sparsemax`][cptmarl.agents.distributional.sparsemax]: it has exact
    zeros, but a probability leaves 0 quadratically in the logits, not linearly, which was meant
    to make a small probability that changes smoothly with the input (a rare win) easier to
    fit. Measured on T2 it still underestimates rare wins (docs/learner.md). ``tau`` over the
    top ``k`` sorted entries solves ``sum (z_i - tau)**2 = 1``:
    ``tau = mean - sqrt(1/k - (mean(z**2) - mean**2))``; the support is the largest ``k`` whose
    ``tau`` lies below its ``k``-th entry.
    """
    zs = z.sort(-1, descending=True).values
    k = torch.arange(1, z.shape[-1] + 1, device=z.device, dtype=z.dtype)
    mean = zs.cumsum(-1) / k
    mean_sq = (zs * zs).cumsum(-1) / k
    # clamped above 0, not at it: the sqrt's gradient at the rows off the support must be finite
    # (0 * inf would be NaN), and the support's own row is positive anyway
    delta = (1.0 / k - (mean_sq - mean * mean)).clamp(min=1e-12)
    tau = mean - delta.sqrt()
    support = (tau <= zs).sum(-1, keepdim=True)
    return (z - tau.gather(-1, support - 1)).clamp(min=0) ** 2


def mixture_crps(
    locs: torch.Tensor, probs: torch.Tensor, target_locs: torch.Tensor, target_probs: torch.Tensor
) -> torch.Tensor:
    """Expected CRPS of a predicted discrete distribution against a target one.

    Args:
        locs, probs: ``[..., K]`` the predicted atoms and their probabilities (rows sum to 1).
        target_locs, target_probs: ``[..., K']`` the target distribution (no gradient flows
            into it).

    Returns: ``[...]``, ``E_{y~Q} CRPS(P, y) = sum_jk p_k q_j |z_k - y_j| - 1/2 sum_kl p_k p_l
    |z_k - z_l|``. The CRPS is a strictly proper scoring rule, so the expected loss is smallest
    when ``P`` is the target distribution; it equals the Cramér distance between ``P`` and
    ``Q`` up to a term that does not depend on ``P``. Unlike quantile regression, whose atom at
    a level next to a jump of the target CDF gets almost no signal, its gradient in a
    probability is proportional to the gap it misplaces.
    """
    y, q = target_locs.detach(), target_probs.detach()
    cross = probs.unsqueeze(-1) * q.unsqueeze(-2) * (locs.unsqueeze(-1) - y.unsqueeze(-2)).abs()
    spread = (
        probs.unsqueeze(-1) * probs.unsqueeze(-2) * (locs.unsqueeze(-1) - locs.unsqueeze(-2)).abs()
    )
    return cross.sum((-2, -1)) - 0.5 * spread.sum((-2, -1))


def mixture_unit_mass_surrogate(
    locs: torch.Tensor,
    logits: torch.Tensor,
    target_locs: torch.Tensor,
    target_probs: torch.Tensor,
    kind: str = "softmax",
) -> torch.Tensor:
    """The ``unit_mass`` training rule of a mixture critic: ``[...]``, a surrogate whose
    gradient (not its value: log [`mixture_crps`][cptmarl.agents.distributional.mixture_crps]) is
    the step.

    Why: the CRPS gradient in atom ``k``'s location carries a factor ``p_k`` and the softmax
    adds another to its logit, so an atom whose probability falls near 0 early stops moving and
    stays dead. A 5% outcome is then left out for good, and CPT, which weighs rare outcomes most,
    sees a near-sure amount (the lottery). Here every atom moves as if it had unit mass:

    * location ``k`` descends ``g_k = sum_j q_j sign(z_k - y_j) - sum_l p_l sign(z_k - z_l)``,
      the CRPS gradient divided by ``p_k``;
    * logit ``k`` descends ``(h_k - mean_l h_l) / s`` with ``h_k = d CRPS / d p_k``, centred so
      that the logits do not drift together, and divided by the mean spread
      ``s = (E_Q|Y - Y'| + E_P|Z - Z'|) / 2`` (at least 1e-3) to be free of the return's units.

    Both are descent directions of the CRPS (their inner products with its gradient are
    ``sum_k p_k g_k^2`` and ``sum_k p_k (h_k - h_bar)^2 / s``, with ``h_bar = sum_k p_k h_k``),
    and the fixed points with every ``p_k > 0`` are the CRPS's. ``kind``: how the logits become
    probabilities ([`atom_probs`][cptmarl.agents.distributional.atom_probs]).
    """
    with torch.no_grad():
        p, z = atom_probs(logits, kind), locs.detach()
        y, q = target_locs.detach(), target_probs.detach()
        to_target = z.unsqueeze(-1) - y.unsqueeze(-2)  # [..., K, K']
        to_self = z.unsqueeze(-1) - z.unsqueeze(-2)  # [..., K, K]
        q_j, p_l = q.unsqueeze(-2), p.unsqueeze(-2)
        g = (q_j * to_target.sign()).sum(-1) - (p_l * to_self.sign()).sum(-1)
        h = (q_j * to_target.abs()).sum(-1) - (p_l * to_self.abs()).sum(-1)
        pair = q.unsqueeze(-1) * q_j * (y.unsqueeze(-1) - y.unsqueeze(-2)).abs()
        spread = 0.5 * (pair.sum((-2, -1)) + (p.unsqueeze(-1) * p_l * to_self.abs()).sum((-2, -1)))
        h = (h - h.mean(-1, keepdim=True)) / spread.clamp_min(1e-3).unsqueeze(-1)
    return (locs * g).sum(-1) + (logits * h).sum(-1)


def episode_outcome(
    atoms: torch.Tensor, gain: torch.Tensor | None, discount: torch.Tensor | None
) -> torch.Tensor:
    """Atoms of the episode's discounted outcome, ``gain + discount * atoms``, from atoms
    ``[S, N, B, K]`` of the return to go, the gain so far ``[S, N, B]`` and the discount
    ``gamma**t`` ``[S, N, B]`` (or ``[S, 1, B]``) of the row's step; ``atoms`` if gain is None."""
    if gain is None:
        return atoms
    return gain.unsqueeze(-1) + discount.unsqueeze(-1) * atoms


def mixture_value(
    locs: torch.Tensor,
    probs: torch.Tensor,
    params: CPTParams,
    is_cpt: torch.Tensor,
    gain: torch.Tensor | None = None,
    discount: torch.Tensor | None = None,
) -> torch.Tensor:
    """Like [`atoms_value`][cptmarl.agents.distributional.atoms_value] for atoms ``[S, N, B, K]``
    with probabilities ``[S, N, B, K]``: the exact CPT value of the discrete distribution for CPT
    agents, its mean for the others."""
    outcome = episode_outcome(locs, gain, discount).permute(2, 0, 1, 3)
    cpt = cpt_value_batched(outcome, probs.permute(2, 0, 1, 3), params).permute(1, 2, 0)
    return torch.where(is_cpt.unsqueeze(-1), cpt, (probs * locs).sum(-1))


def atoms_value(
    atoms: torch.Tensor,
    params: CPTParams,
    is_cpt: torch.Tensor,
    gain: torch.Tensor | None = None,
    discount: torch.Tensor | None = None,
) -> torch.Tensor:
    """Each agent's objective of its predicted return distribution.

    Args:
        atoms: ``[S, N, B, M]`` equally likely atoms of each agent's return (to go).
        params: stacked CPT parameters with tensor fields ``[S, N, 1]``.
        is_cpt: ``[S, N]`` bool; CPT agents get the CPT value, the others the mean.
        gain, discount: ``[S, N, B]`` each, or None: CPT agents then value the episode's
            outcome ``gain + discount * atoms``
            ([`episode_outcome`][cptmarl.agents.distributional.episode_outcome]). The others keep
            the mean of the return to go: it ranks actions as the outcome's mean does.

    Returns: ``[S, N, B]``.
    """
    # Rows first, so that the [S, N, 1] parameters broadcast against [B, S, N, M] unchanged.
    outcome = episode_outcome(atoms, gain, discount).permute(2, 0, 1, 3)
    cpt = cpt_estimate(outcome, params, dim=-1, check_finite=False)
    return torch.where(is_cpt.unsqueeze(-1), cpt.permute(1, 2, 0), atoms.mean(-1))


class DistributionalCPTMADDPG(CPTMADDPG):
    """The ``distributional`` variant; same interface as
    [`CPTMADDPG`][cptmarl.agents.maddpg.CPTMADDPG] (``act``, ``update``, ``state_dict``), with
    quantile critics of ``spec.n_quantiles`` atoms.

    Only learning agents own networks (``L`` of the ``N`` agents): a fixed-policy agent's
    action comes from its rule, and no critic here needs another agent's critic, so stacking
    networks for fixed agents would only cost time (5 of 6 with five fixed bidders).
    """

    variants = ("distributional",)

    def _network_agents(self) -> list[int]:
        return [i for i in range(self.N) if i not in self.fixed]

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        # the critics' quantile levels [M], built once, not in every update
        self._taus = quantile_levels(self.spec.n_quantiles, self.device)

    def _sees_everyone(self) -> bool:
        return self.spec.critic_input == "central"

    def _critic_shape(self) -> tuple[int, int]:
        spec = self.spec
        if spec.critic_input == "own":
            width = self.D + self.A  # padded own observation and action
        else:
            width = sum(spec.obs_dims) + sum(spec.action_dims)
        return width, self._out_width

    @property
    def _out_width(self) -> int:
        spec = self.spec
        return spec.n_quantiles if spec.distribution == "quantile" else 2 * spec.n_atoms

    def _dist(self, critic, obs, own, others):
        """``(atoms, logits)`` ``[S, L, B, K]`` each; logits is None for quantile critics (their
        atoms are equally likely); a mixture's probabilities are ``self._probs(logits)``."""
        out = self._atoms(critic, obs, own, others)
        if self.spec.distribution == "quantile":
            return out, None
        locs, logits = out.chunk(2, dim=-1)  # output width 2K
        return locs, logits

    def _probs(self, logits: torch.Tensor) -> torch.Tensor:
        """The mixture's atom probabilities, as ``spec.atom_probs`` makes them."""
        return atom_probs(logits, self.spec.atom_probs)

    def _learners(self, x: torch.Tensor) -> torch.Tensor:
        """Rows of the learning agents along dim 1 (``[S, N, ...]`` -> ``[S, L, ...]``)."""
        return x if self.net_index is None else x.index_select(1, self.net_index)

    def _per_agent(self, x: torch.Tensor) -> torch.Tensor:
        """``[S, L]`` learner statistics -> ``[S, N]`` (zeros for fixed agents)."""
        if self.net_index is None:
            return x
        return x.new_zeros(self.S, self.N).index_copy(1, self.net_index, x)

    def _atoms(self, critic, obs: torch.Tensor, own: torch.Tensor, others: torch.Tensor):
        """Atoms ``[S, L, B, M]`` of every learner's critic.

        obs: ``[S, N, B, D]`` padded observations; own: ``[S, N, B, A]`` the action each agent
        is evaluated at; others: ``[S, N, B, A]`` everyone's actions (for the central critic,
        in which agent ``i``'s own slot is replaced by ``own[:, i]``).
        """
        S, N, B, _ = obs.shape
        if self.layout is not None:
            own_l = self._learners(own)  # [S, L, B, A]
            return self.layout.values(critic, obs.transpose(1, 2), own_l, others.transpose(1, 2))
        if self.spec.critic_input == "own":
            inp = torch.cat([self._learners(obs), self._learners(own)], dim=-1)
            return critic(inp.reshape(self.G, B, -1)).view(S, -1, B, self._out_width)
        # the joint input at the actions ``others``, each learner's own entry changed to its
        # ``own`` (own_action_mlp: no gradient through the wide observation part)
        x = self._joint(obs.transpose(1, 2), self.obs_index)  # [S, B, Dx]
        a_joint = self._joint(others.transpose(1, 2), self.act_index)  # [S, B, Ax]
        joint = torch.cat([x, a_joint], dim=-1)
        L = self.G // S
        inp = joint.unsqueeze(1).expand(S, L, B, joint.shape[-1]).reshape(self.G, B, -1)
        mask = self._learners(self.action_mask.view(1, N, 1, self.A))
        change = (self._learners(own) - self._learners(others)) * mask  # [S, L, B, A]
        out = own_action_mlp(
            critic.weights, critic.biases, inp, self.own_rows, change.reshape(self.G, B, -1)
        )
        return out.view(S, L, B, self._out_width)

    def _update(
        self, batch: Batch, train_actor: bool, adam: dict | None, search: SearchDraws | None = None
    ) -> dict:
        """One critic step (quantile-Huber, CRPS or unit-mass), one actor step (unless
        ``train_actor`` is False) and a Polyak update for every network (see
        [`CPTMADDPG.update`][cptmarl.agents.maddpg.CPTMADDPG.update], eager or compiled, and
        ``CPTMADDPG._step``).

        Returns device tensors: ``critic_loss``, ``actor_loss`` (minus the CPT value or mean of
        the predicted distribution at the actor's action), ``phi`` (the same CPT value, for
        logging), ``scale`` (ones) and ``clipped`` (zero); all ``[S, N]`` (0 for fixed agents)
        except ``clipped``.
        """
        spec = self.spec
        obs, actions = batch.obs.transpose(1, 2), batch.actions.transpose(1, 2)
        taus = self._taus
        with torch.no_grad():
            rewards = self._learners(batch.rewards.transpose(1, 2)).unsqueeze(-1)  # [S, L, B, 1]
            if spec.bootstrap:
                next_obs = batch.next_obs.transpose(1, 2)
                a_next = self._policy(self.target_actor, next_obs)
                z_next, logits_next = self._dist(self.target_critic, next_obs, a_next, a_next)
                not_done = (~batch.terminated).to(rewards.dtype).view(self.S, 1, -1, 1)
                target = rewards + spec.gamma * not_done * z_next  # [S, L, B, M]
                q_next = None if logits_next is None else self._probs(logits_next)
            else:  # one-shot: the target distribution is the reward, one atom of mass 1
                target = rewards
                q_next = None if spec.distribution == "quantile" else torch.ones_like(rewards)

        def critic_objective(critic):
            z, logits = self._dist(critic, obs, actions, actions)
            if logits is None:
                loss = quantile_huber_loss(z, target, taus, spec.huber_kappa).mean(-1)  # [S, L]
                return loss, loss
            if spec.mixture_loss == "unit_mass":
                step = mixture_unit_mass_surrogate(z, logits, target, q_next, spec.atom_probs)
                step = step.mean(-1)
                with torch.no_grad():  # what is logged: the CRPS itself
                    crps = mixture_crps(z, self._probs(logits), target, q_next).mean(-1)
                return step, crps
            loss = mixture_crps(z, self._probs(logits), target, q_next).mean(-1)
            return loss, loss

        critic_loss = self._step(self.critic, self.critic_opt, critic_objective, adam, "critic")
        is_cpt = self._learners(self.profiles.is_cpt)
        params = self._learner_params()
        gain = discount = None
        if spec.cpt_outcome == "episode" and batch.gain is not None:
            gain = self._learners(batch.gain.transpose(1, 2))  # [S, L, B]
            discount = batch.gain_discount.unsqueeze(1)  # [S, 1, B]
        target_rows = None
        if search is not None and train_actor:  # the critic-only warm-up: no actor step
            target_rows = self._search_targets(batch, search, params, is_cpt, gain, discount)

        def actor_objective(actor):
            pre = actor.pre_activation(self._learners(obs).reshape(self.G, -1, self.D))
            mu = self._policy(actor, obs, pre)
            # gradients are taken for the actor's weights only (see _step), not the critic's
            z_pi, logits_pi = self._dist(self.critic, obs, mu, actions)
            value = self._value(z_pi, logits_pi, params, is_cpt, gain, discount)
            loss = -value.mean(-1) + self._saturation(pre)  # [S, L]
            if target_rows is not None:
                rows = self._learners(mu)[:, :, : search.rows]  # [S, L, R, A]
                loss = loss + spec.action_search_weight * pull_loss(rows, *target_rows)
            return loss, (loss, value)

        # train_actor False: the critic's warm-up, the loss is logged, not used
        actor_loss, value = self._step(
            self.actor, self.actor_opt, actor_objective, adam, "actor", train_actor
        )
        self._track_targets()
        value = self._per_agent(value.detach().mean(-1))
        return {
            "critic_loss": self._per_agent(critic_loss.detach()),
            "actor_loss": self._per_agent(actor_loss.detach()),
            "phi": value,
            "scale": torch.ones_like(value),
            "clipped": torch.zeros((), dtype=torch.long, device=self.device),
        }

    def _value(self, z, logits, params, is_cpt, gain, discount) -> torch.Tensor:
        """Each learner's objective ``[S, L, B]`` of its critic's output ``(z, logits)``."""
        if logits is None:
            return atoms_value(z, params, is_cpt, gain, discount)
        return mixture_value(z, self._probs(logits), params, is_cpt, gain, discount)

    @torch.no_grad()
    def _search_targets(self, batch, search: SearchDraws, params, is_cpt, gain, discount):
        """The action search on the first ``R`` rows of ``batch``: each learner's best
        candidate ``[S, L, R, A]`` by its own CPT value (or mean) of its critic's distribution,
        and the gain ``[S, L, R]`` over the actor's action
        ([`cptmarl.agents.action_search`][cptmarl.agents.action_search])."""
        S, N, R, A = self.S, self.N, search.rows, self.A
        obs = batch.obs[:, :R].transpose(1, 2)  # [S, N, R, D]
        mu = self._learners(self._policy(self.actor, obs))  # [S, L, R, A]
        cands = search_candidates(mu, search, self.spec.action_search_sigma)
        L, K = cands.shape[1], cands.shape[-2]
        own = cands.reshape(S, L, R * K, A)
        if self.net_index is not None:
            own = own.new_zeros(S, N, R * K, A).index_copy(1, self.net_index, own)
        obs_k = obs.repeat_interleave(K, dim=2)
        others = batch.actions[:, :R].transpose(1, 2).repeat_interleave(K, dim=2)
        if gain is not None:
            gain = gain[..., :R].repeat_interleave(K, dim=-1)
            discount = discount[..., :R].repeat_interleave(K, dim=-1)
        z, logits = self._dist(self.critic, obs_k, own, others)
        value = self._value(z, logits, params, is_cpt, gain, discount)
        return best_candidate(cands, value.view(S, L, R, K))

    def _learner_params(self) -> CPTParams:
        """The learners' rows of the stacked CPT parameters (tensor fields ``[S, L, 1]``)."""
        p = self.profiles.params
        if self.net_index is None:
            return p
        rows = {
            f: self._learners(getattr(p, f))
            for f in NUMERIC_FIELDS
            if isinstance(getattr(p, f), torch.Tensor)
        }
        return p.replace(validate=False, **rows)
