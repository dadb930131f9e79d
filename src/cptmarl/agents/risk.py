"""The CPT pieces of CPT-MADDPG as pure functions of explicit tensors (no networks, no env).

Shapes: ``S`` stacked seeds, ``N`` agents, ``B`` batch rows. Per-agent CPT parameters are
stacked tensors ``[S, N, 1]`` inside one [`CPTParams`][cptmarl.cpt.CPTParams], so they broadcast
against per-agent rows ``[S, N, B]``. Risk-neutral agents carry identity parameters
(alpha = beta = lam = 1, identity-like weights) *and* are masked out where the paper's formulas
would still change them (Phi), so that a neutral agent is exactly a MADDPG agent.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch

from cptmarl.cpt import CPTParams, cpt_estimate, utility

#: Weighting parameters a neutral agent carries when CPT agents use TK/Prelec weighting
#: (1.0 makes both of them the identity).
NEUTRAL_WEIGHT_PARAM = 1.0


@dataclass(frozen=True)
class RiskProfiles:
    """Stacked risk profiles of all (seed, agent) pairs.

    params: CPT parameters with tensor fields ``[S, N, 1]``.
    is_cpt: ``[S, N]`` bool, False for risk-neutral agents.
    w_plus_const, w_minus_const: ``[S, N, 1]`` constant weights (w+)', (w-)' of the
        observability critic (paper §5.1, Table 1).
    visibility: ``[N, N]`` float, row ``i`` = weights of the agents whose transforms agent ``i``
        averages in phi_cross (rows sum to 1).
    """

    params: CPTParams
    is_cpt: torch.Tensor
    w_plus_const: torch.Tensor
    w_minus_const: torch.Tensor
    visibility: torch.Tensor


def terminal_cpt_value(
    episode_return: torch.Tensor,
    episode_end: torch.Tensor,
    params: CPTParams,
    is_cpt: torch.Tensor,
    min_terminal: int,
) -> torch.Tensor:
    """Phi_i of Eq. 8: CPT value of the episode returns of a batch's terminal rows.

    Args:
        episode_return: ``[S, B, N]`` discounted episode returns of the batch rows.
        episode_end: ``[S, B]`` bool, rows that end an episode (only those enter Phi).
        params: stacked CPT parameters ``[S, N, 1]``.
        is_cpt: ``[S, N]``; neutral agents get Phi = 0.
        min_terminal: fewer terminal rows than this in a seed's batch gives Phi = 0 (neutral).

    Returns: ``[S, N]``.
    """
    returns = episode_return.transpose(1, 2)  # [S, N, B]
    mask = episode_end.unsqueeze(1).expand_as(returns)
    # No finiteness check here (it would sync every update): Phi is logged, and the runner
    # stops on a non-finite logged value.
    phi = cpt_estimate(
        returns, params, dim=-1, mask=mask, check_finite=False, min_count=min_terminal
    )
    return torch.where(is_cpt, phi, torch.zeros_like(phi))


def actor_scale(phi: torch.Tensor, nu: float, exp_clip: float) -> tuple[torch.Tensor, torch.Tensor]:
    """``exp(clip(nu * Phi, -exp_clip, exp_clip))`` and how many entries were clipped.

    The clip keeps the scale finite (exp(88) overflows float32); ``nu = 0`` gives exactly 1.
    """
    z = nu * phi
    clipped = (z.abs() > exp_clip).sum()
    return torch.exp(z.clamp(-exp_clip, exp_clip)), clipped


def phi_cross(values: torch.Tensor, profiles: RiskProfiles, params: CPTParams | None = None):
    """phi_cross of §5.1 applied to each agent's critic value.

    For agent ``i`` and value ``R``: the mean over the agents ``j`` it sees of
    ``w'_{j,+} R^{alpha_j}`` if ``R >= 0`` else ``-w'_{j,-} lam_j (-R)^{alpha_j}`` (losses stay
    negative). With identity parameters and unit constants it is ``R`` itself.

    Args:
        values: ``[S, N, B]`` (agent ``i``'s row is transformed by its visible agents).
        params: the CPT parameters to use (default ``profiles.params``); pass learnable ones to
            differentiate through alpha and lambda.

    Returns: ``[S, N, B]``.
    """
    p = profiles.params if params is None else params
    # Transform of agent j applied to agent i's value: [S, N(i), N(j), B].
    alpha_j = p.alpha.transpose(1, 2).unsqueeze(-1)  # [S, 1, N, 1]
    lam_j = p.lam.transpose(1, 2).unsqueeze(-1)
    wp = profiles.w_plus_const.transpose(1, 2).unsqueeze(-1)
    wm = profiles.w_minus_const.transpose(1, 2).unsqueeze(-1)
    # validated where profiles and adaptive parameters are built; a check here would sync
    transform = CPTParams(
        alpha=alpha_j,
        beta=alpha_j,
        lam=lam_j,
        gamma=1.0,
        delta=1.0,
        weighting="identity",
        validate=False,
    )
    r = values.unsqueeze(2)  # [S, N, 1, B]
    u = utility(r, transform)  # x^a_j for gains, -lam_j (-x)^a_j for losses
    t = torch.where(r >= 0, wp * u, wm * u)
    return torch.einsum("snjb,nj->snb", t, profiles.visibility)


def cpt_target(
    rewards: torch.Tensor,
    next_values: torch.Tensor,
    not_done: torch.Tensor,
    gamma: float,
    profiles: RiskProfiles,
    params: CPTParams | None = None,
) -> torch.Tensor:
    """Observability critic target ``y_i = u_i(r_i) + gamma (1 - done) phi_cross(Q'_i)``.

    rewards, next_values: ``[S, N, B]``; not_done: ``[S, 1, B]`` float. Returns ``[S, N, B]``.
    """
    p = profiles.params if params is None else params
    return utility(rewards, p) + gamma * not_done * phi_cross(next_values, profiles, p)


@dataclass(frozen=True)
class AgentRisk:
    """One agent's risk attitude: CPT parameters, or None for a risk-neutral agent.

    ``policy`` is set for a fixed-policy agent (it follows that rule and never learns; its
    ``params`` are None): the config entry, e.g. ``"bne"``, ``{"linear": 0.5}`` or
    ``{"checkpoint": RUN_DIR, "agent": NAME}``.
    """

    params: CPTParams | None = None
    w_plus_const: float = 1.0
    w_minus_const: float = 1.0
    policy: Any = None
    #: where the parameters came from, for agents.json (e.g. the type drawn from a population)
    origin: dict | None = None

    @property
    def is_cpt(self) -> bool:
        return self.params is not None

    @property
    def is_fixed(self) -> bool:
        return self.policy is not None


def build_profiles(
    risks: list[AgentRisk],
    n_seeds: int,
    visibility: torch.Tensor,
    device: torch.device | str = "cpu",
) -> RiskProfiles:
    """Stack per-agent risk attitudes into ``[S, N, 1]`` tensors (same for every seed).

    CPT agents must share one weighting family; neutral agents get the parameters that make it
    the identity (and identity utility). ``visibility`` is ``[N, N]`` 0/1 (agent i sees j); each
    agent always sees itself, rows are normalised to sum to 1.
    """
    kinds = {r.params.weighting for r in risks if r.params is not None}
    if len(kinds) > 1:
        raise ValueError(f"CPT agents must share one weighting family, got {sorted(kinds)}")
    weighting = kinds.pop() if kinds else "identity"
    pwl: dict[str, Any] = {}
    if weighting == "pwl":
        # pwl lists are plain data, not stackable tensors: CPT agents must share them. Neutral
        # agents carry them too, but every place weighting enters masks neutral agents out.
        lists = {(r.params.pwl_gain, r.params.pwl_loss) for r in risks if r.params is not None}
        if len(lists) > 1:
            raise ValueError("CPT agents with pwl weighting must share pwl_gain and pwl_loss")
        gain, loss = lists.pop()
        pwl = {"pwl_gain": gain, "pwl_loss": loss}

    def column(get) -> torch.Tensor:
        values = torch.tensor([float(get(r)) for r in risks], dtype=torch.float32, device=device)
        return values.view(1, -1, 1).expand(n_seeds, -1, 1).contiguous()

    def field(name: str, neutral: float):
        return column(lambda r: getattr(r.params, name) if r.params is not None else neutral)

    # llo/prelec2 also stack their elevations (1.0 with curvature 1.0 is the identity)
    elevations = (
        {name: field(name, 1.0) for name in ("elevation_gain", "elevation_loss")}
        if weighting in ("llo", "prelec2")
        else {}
    )
    params = CPTParams(
        alpha=field("alpha", 1.0),
        beta=field("beta", 1.0),
        lam=field("lam", 1.0),
        gamma=field("gamma", NEUTRAL_WEIGHT_PARAM),
        delta=field("delta", NEUTRAL_WEIGHT_PARAM),
        # a float 0 when no agent moves its reference point: the estimator then skips the shift
        ref=field("ref", 0.0) if any(r.params and float(r.params.ref) for r in risks) else 0.0,
        weighting=weighting,
        **pwl,
        **elevations,
    )
    is_cpt = torch.tensor([r.is_cpt for r in risks], device=device).expand(n_seeds, -1)
    vis = visibility.to(device=device, dtype=torch.float32).clone()
    vis.fill_diagonal_(1.0)
    vis = vis / vis.sum(-1, keepdim=True)
    return RiskProfiles(
        params=params,
        is_cpt=is_cpt.contiguous(),
        w_plus_const=column(lambda r: r.w_plus_const),
        w_minus_const=column(lambda r: r.w_minus_const),
        visibility=vis,
    )
