"""Grid best responses in one-shot games: how much an agent's CPT value could still rise.

For one agent ``i`` of a one-shot env with an action grid
([`ActionGrid`][cptmarl.envs.base.ActionGrid]): at every grid observation ``o_k`` (a value, a
case) and for every candidate action ``a_j`` the agent's outcome (endowment + reward) is drawn
``M`` times against the other agents' fixed policies, and the CPT value of those ``M`` outcomes
estimates the ex-interim value ``V(o_k, a_j)``. All candidates are scored on **common random
numbers**: before each one the env is reset with the same seed and conditioned on the same
observations, so the rivals' values, tie-breaks and lottery draws are the same for every action.

The best action at ``o_k`` is picked on one sample set (A) and re-scored, with the policy's own
action, on an independent set (B). On set A the maximum of many noisy estimates is biased up
(the winner's curse); on set B it is not, so the reported

    eps(o_k) = V_B(o_k, best_A(o_k)) - V_B(o_k, mu_i(o_k))

is a fair estimate of what the grid's best action gains over the policy (the policy's own action
is a candidate too, so where it wins on set A, ``eps(o_k)`` is 0; it can still be slightly
negative where a grid action won on A by chance). The ex-ante ``eps`` is its mean over the
observation distribution (the grid's quadrature weights). Its CI: the observations' estimates are
independent (each has its own samples), so ``Var(eps) = sum_k w_k^2 Var(eps(o_k))``, with each
``Var(eps(o_k))`` from a bootstrap of set B's samples at ``o_k`` (resampled jointly for both
actions, as they share their random numbers), and the interval is normal. The in-sample ``eps``
of set A is reported beside it.

Certainty equivalents: ``CE = ref + u^{-1}(V)`` of each value; ``eps_ce`` is the ex-ante mean of
``CE_best - CE_policy`` (money units). A risk-neutral judge has identity parameters, so its
``V`` and ``CE`` are the mean outcome.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import torch

from cptmarl.cpt import CPTParams, cpt_estimate, inverse_utility
from cptmarl.envs.base import ActionGrid, MultiAgentEnv, Obs, endowment

#: ``joint_policy(obs)`` -> every seed's noise-free actions ``[S, N, E, A]`` for the per-agent
#: observations ``obs`` (a list of ``[E, obs_dims[j]]`` tensors).
JointPolicy = Callable[[Obs], torch.Tensor]

F64 = torch.float64


class GridEpsilon(NamedTuple):
    """One (seed, agent) result of [`grid_epsilon`][cptmarl.verify.grid.grid_epsilon].

    Ex-ante figures are floats; per-observation ones are float64 ``[K]`` tensors.
    """

    cpt_policy: float  # ex-ante mean of V_B(o, mu(o))
    cpt_best: float  # ex-ante mean of V_B(o, best_A(o))
    epsilon: float  # cpt_best - cpt_policy (utility units)
    epsilon_ce: float  # ex-ante mean of CE_best - CE_policy (money units)
    ci: tuple[float, float]  # bootstrap CI of epsilon
    ci_ce: tuple[float, float]  # bootstrap CI of epsilon_ce
    epsilon_in_sample: float  # the same on set A, where the best action was picked
    n_samples: int  # outcomes drawn per set (K observations x M samples)
    by_obs_epsilon: torch.Tensor
    by_obs_epsilon_ce: torch.Tensor
    best_action: torch.Tensor  # readable best action at each observation (e.g. the bid)
    policy_action: torch.Tensor  # readable policy action at each observation


def _conditioned(env: MultiAgentEnv, seed: int, agent: int, rows: torch.Tensor) -> Obs:
    env.reset(seed)
    return env.condition(agent, rows)  # type: ignore[attr-defined]


def _outcomes(
    env: MultiAgentEnv, seed: int, agent: int, rows: torch.Tensor, actions: list[torch.Tensor]
) -> torch.Tensor:
    """Agent ``agent``'s outcome (endowment + reward) in every copy, ``[E]`` float64: the env
    reset with ``seed`` and conditioned on ``rows``, then stepped once with ``actions``."""
    _conditioned(env, seed, agent, rows)
    start = endowment(env)[:, agent]
    _, rewards, _, _, _ = env.step(actions)
    return (start + rewards[:, agent]).to(F64)


def is_mean_judge(params: CPTParams) -> bool:
    """Identity utility and weighting with reference point 0: the CPT value is the mean."""
    return (
        params.weighting == "identity"
        and (params.alpha, params.beta, params.lam) == (1.0, 1.0, 1.0)
        and params.ref == 0.0
    )


def _values(x: torch.Tensor, params: CPTParams) -> torch.Tensor:
    """CPT values of the empirical distributions along the last dim (float64)."""
    if is_mean_judge(params):
        return x.mean(dim=-1)  # the same number, without the sort
    return cpt_estimate(x, params, dim=-1)


def _readable(grid: ActionGrid, actions: torch.Tensor) -> torch.Tensor:
    """Actions ``[K, A]`` in the grid's readable units (exact for the 1-d monotone grids of the
    built-in envs; NaN where an action has several numbers)."""
    if grid.actions.shape[1] != 1:
        return torch.full((actions.shape[0],), float("nan"), dtype=F64)
    x = grid.actions[:, 0].to(F64)
    y = grid.action_values.to(F64)
    a = actions[:, 0].to(F64).clamp(float(x.min()), float(x.max()))
    order = torch.argsort(x)
    x, y = x[order], y[order]
    k = torch.searchsorted(x, a).clamp(1, len(x) - 1)
    t = (a - x[k - 1]) / (x[k] - x[k - 1])
    return y[k - 1] + t * (y[k] - y[k - 1])


def grid_epsilon(
    env: MultiAgentEnv,
    grid: ActionGrid,
    joint_policy: JointPolicy,
    agent: int,
    params: list[CPTParams],
    samples: int,
    seeds: tuple[int, int],
    *,
    n_boot: int = 40,
    level: float = 0.95,
    boot_seed: int = 0,
) -> list[GridEpsilon]:
    """Grid ε of agent ``agent`` for every seed of ``joint_policy``, one judge each.

    Args:
        env: the env with ``num_envs == K * samples`` copies (``K`` = the grid's observations).
        grid: the agent's [`ActionGrid`][cptmarl.envs.base.ActionGrid].
        joint_policy: every seed's noise-free actions ``[S, N, E, A]`` for per-agent
            observations (a list of ``[E, d_j]``); the other agents follow it as fixed policies.
        agent: the agent judged.
        params: the judge's CPT parameters, one per seed (``S`` entries; risk-neutral
            parameters judge by the mean).
        samples: ``M``, outcomes drawn per observation and action in each set.
        seeds: env seeds of set A (selection) and set B (scoring).
        n_boot, level, boot_seed: the bootstrap's resamples (for the per-observation
            variances), the CI level and the bootstrap generator's seed.

    Returns: one [`GridEpsilon`][cptmarl.verify.grid.GridEpsilon] per seed.
    """
    K, M = grid.observations.shape[0], samples
    E = K * M
    if env.num_envs != E:
        raise ValueError(f"env has {env.num_envs} copies; the grid needs K * M = {E}")
    rows = grid.observations.to(env.device).repeat_interleave(M, dim=0)  # [E, d]
    A_i = env.action_dims[agent]
    weights = grid.weights.to(F64)
    seed_a, seed_b = seeds

    def policy_actions(seed: int) -> torch.Tensor:
        return joint_policy(_conditioned(env, seed, agent, rows))  # [S, N, E, A]

    def joint(actions: torch.Tensor, s: int, own: torch.Tensor) -> list[torch.Tensor]:
        out = [actions[s, j, :, : env.action_dims[j]] for j in range(env.n_agents)]
        out[agent] = own
        return out

    cand = grid.actions.to(env.device)  # [J, A_i]
    acts_a, acts_b = policy_actions(seed_a), policy_actions(seed_b)
    S = acts_a.shape[0]
    if len(params) != S:
        raise ValueError(f"params: {len(params)} judges for {S} seeds")
    results = []
    gen = torch.Generator().manual_seed(boot_seed)
    for s in range(S):
        p = params[s]
        own_a = acts_a[s, agent, :, :A_i]
        # set A: every candidate and the policy itself
        v_pol_a = _values(
            _outcomes(env, seed_a, agent, rows, joint(acts_a, s, own_a)).view(K, M), p
        )
        v_cand = torch.stack(
            [
                _values(
                    _outcomes(env, seed_a, agent, rows, joint(acts_a, s, c.expand(E, A_i))).view(
                        K, M
                    ),
                    p,
                )
                for c in cand
            ],
            dim=1,
        )  # [K, J]
        best_j = v_cand.argmax(dim=1)  # [K]
        keep = v_pol_a >= v_cand.max(dim=1).values  # the policy's own action wins on A
        best_a = torch.where(keep, v_pol_a, v_cand.max(dim=1).values)
        eps_in = float(((best_a - v_pol_a) * weights).sum())
        # set B: the picked action and the policy, on fresh common random numbers
        own_b = acts_b[s, agent, :, :A_i]
        pick = cand[best_j].repeat_interleave(M, dim=0)  # [E, A_i]
        pick = torch.where(keep.repeat_interleave(M).unsqueeze(1), own_b, pick)
        x_best = _outcomes(env, seed_b, agent, rows, joint(acts_b, s, pick)).view(K, M)
        x_pol = _outcomes(env, seed_b, agent, rows, joint(acts_b, s, own_b)).view(K, M)
        vb, vp = _values(x_best, p), _values(x_pol, p)
        ceb, cep = inverse_utility(vb, p), inverse_utility(vp, p)
        eps_k, eps_ce_k = vb - vp, ceb - cep
        var, var_ce = _bootstrap_variances(x_best, x_pol, p, n_boot, gen)
        z = float(torch.distributions.Normal(0.0, 1.0).icdf(torch.tensor(0.5 + level / 2)))
        eps, eps_ce = float((eps_k * weights).sum()), float((eps_ce_k * weights).sum())
        half = z * float((weights**2 * var).sum().sqrt())
        half_ce = z * float((weights**2 * var_ce).sum().sqrt())
        best_readable = grid.action_values.to(F64)[best_j.cpu()]
        policy_readable = _readable(grid, own_b.view(K, M, A_i)[:, 0].cpu())
        results.append(
            GridEpsilon(
                cpt_policy=float((vp * weights).sum()),
                cpt_best=float((vb * weights).sum()),
                epsilon=eps,
                epsilon_ce=eps_ce,
                ci=(eps - half, eps + half),
                ci_ce=(eps_ce - half_ce, eps_ce + half_ce),
                epsilon_in_sample=eps_in,
                n_samples=E,
                by_obs_epsilon=eps_k.cpu(),
                by_obs_epsilon_ce=eps_ce_k.cpu(),
                best_action=torch.where(keep.cpu(), policy_readable, best_readable),
                policy_action=policy_readable,
            )
        )
    return results


def _bootstrap_variances(
    x_best: torch.Tensor,
    x_pol: torch.Tensor,
    params: CPTParams,
    n_boot: int,
    gen: torch.Generator,
    chunk: int = 10,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Bootstrap variances ``[K]`` of ``eps(o_k)`` and ``eps_ce(o_k)``: set B's ``M`` samples at
    each observation drawn with replacement ``n_boot`` times, the same draw for both actions."""
    K, M = x_best.shape
    eps, eps_ce = [], []
    for start in range(0, n_boot, chunk):
        n = min(chunk, n_boot - start)
        idx = torch.randint(M, (n, K, M), generator=gen).to(x_best.device)
        vb = _values(x_best.expand(n, K, M).gather(-1, idx), params)  # [n, K]
        vp = _values(x_pol.expand(n, K, M).gather(-1, idx), params)
        eps.append(vb - vp)
        eps_ce.append(inverse_utility(vb, params) - inverse_utility(vp, params))
    return torch.cat(eps).var(dim=0).cpu(), torch.cat(eps_ce).var(dim=0).cpu()
