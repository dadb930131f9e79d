"""Theory checks of the distributional variant: learned behaviour against what CPT predicts.

These are our findings, not the paper's (the report marks them so). Each compares what the
learner did with a curve computed exactly by [`cptmarl.theory`][] (or, for the lottery, by
``cptmarl.envs.lottery`` from [`cptmarl.cpt`][]). Definitions and tolerances were written
before any theory run was looked at; they are not to be tuned to the outcome.

* **T1′** — distributional risk-neutral bidders (``theory-sym-neutral``, self-play, and
  ``theory-br-neutral``, against a Bayes–Nash bidder) bid the Bayes–Nash ``v/2``: per seed,
  mean over v in [10, 90] of |bid − v/2| / v_max < 1.5%.
* **T2** — a TK92 bidder learns its best response against Bayes–Nash bidders
  (``theory-br-cpt`` on v in [10, 60], ``theory-br6-cpt`` on [65, 90], smooth interior ranges
  where the best response wins with probability >= 5%): per seed, mean |bid − BR| / v_max <
  1.5%, and the learned bid is at least twice as close to BR as to Bayes–Nash.
* **T3** — two TK92 bidders in self-play (``theory-sym-cpt``) learn the symmetric CPT
  equilibrium b(v): per seed and bidder, mean over v in [10, 90] of |bid − b(v)| / v_max < 2%.
* **T4** — the fourfold pattern (``theory-fourfold``): in every case the learned exposure is on
  the CPT side of the midpoint between the CPT optimum and the expected-value optimum. Per
  seed, the smallest over cases of (θ − mid) / ((θ_cpt − θ_ev) / 2): > 0.
* **T6** — the casino (``theory-casino-cpt``, ``theory-casino-neutral``; repeated unfair bets,
  Barberis 2012): a TK92 agent with its reference point at break-even learns the sophisticated
  CPT policy θ*(round, gain) of [`cptmarl.theory.casino_sophisticated_policy`][] (it bets
  after losses, stays out after gains): per seed, mean over rounds 0..T−1 and gains −40..40
  (step 5) of |θ − θ*| < 0.10; a risk-neutral agent never bets: per seed, mean θ over the same
  grid < 0.05.
* **T5** — with reference point 10 (``theory-br-cpt-ref10``) losing is a loss, and the best
  response bids *above* v/2: per seed, mean over v in [30, 60] of (bid − v/2) > 0, and mean
  |bid − BR| / v_max < 2%.

All statistics are per seed; verdicts follow from the 95% bootstrap CI over seeds with the
same rules as the paper's findings (see ``cptmarl.reproduction.findings``).
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from cptmarl.reproduction import stats
from cptmarl.reproduction.stats import Estimate, RunData

NEUTRAL_TOLERANCE = 0.015
BR_TOLERANCE = 0.015
BR_CLOSER = 2.0
EQUILIBRIUM_TOLERANCE = 0.02
REF_TOLERANCE = 0.02
CASINO_TOLERANCE = 0.10
CASINO_NEUTRAL_EXPOSURE = 0.05
#: Value ranges of each check (inclusive), on the bid-function grid 0, 1, ..., v_max.
RANGES = {
    "theory-br-cpt": (10.0, 60.0),
    "theory-br6-cpt": (65.0, 90.0),
    "theory-sym-cpt": (10.0, 90.0),
    "theory-br-neutral": (10.0, 90.0),
    "theory-sym-neutral": (10.0, 90.0),
    "theory-br-cpt-ref10": (30.0, 60.0),
}


def learners(run: RunData) -> list[str]:
    """Agents that learn (not fixed-policy)."""
    return run.agents_where(lambda a: a.get("risk") != "fixed")


def agent_params(run: RunData, agent: str):
    """The agent's CPT parameters from ``agents.json`` (None for a neutral agent)."""
    from cptmarl.cpt import CPTParams

    record = next(a for a in run.agents if a["name"] == agent)
    p = record.get("params")
    if not p:
        return None
    keys = ("alpha", "beta", "lam", "gamma", "delta", "weighting", "ref", "pwl_gain", "pwl_loss")
    keys += ("elevation_gain", "elevation_loss")  # llo and prelec2 (a fitted population's types)
    return CPTParams(**{k: p[k] for k in keys if p.get(k) is not None})


def v_max(run: RunData) -> float:
    return float((run.config.get("env_kwargs") or {}).get("v_max", 100.0))


def n_bidders(run: RunData) -> int:
    return len(run.agent_names)


def _bids(run: RunData, agent: str) -> tuple[np.ndarray, np.ndarray]:
    """Values in the run's range and the agent's bids there ``[seeds, grid]``."""
    if run.bids is None:
        raise KeyError(f"run {run.name!r} has no eval/bids.csv")
    lo, hi = RANGES[run.name]
    values = run.bids["value"]
    keep = (values >= lo) & (values <= hi)
    return values[keep], run.bids[agent][:, keep]


def best_response_curve(run: RunData, agent: str, values: np.ndarray) -> np.ndarray:
    """The agent's CPT best response to the run's fixed Bayes-Nash bidders."""
    from cptmarl.theory.auction import best_response

    n = n_bidders(run)
    params = agent_params(run, agent)
    if params is None:  # neutral against Bayes-Nash: the Bayes-Nash bid itself
        return bne_curve(run, values)
    return best_response(values, params, n - 1, (n - 1) / n, v_max(run)).bid.numpy()


def equilibrium_curve(run: RunData, agent: str, values: np.ndarray) -> np.ndarray:
    from cptmarl.theory.auction import symmetric_equilibrium

    params = agent_params(run, agent)
    if params is None:
        return bne_curve(run, values)
    return symmetric_equilibrium(values, params, n_bidders(run), v_max(run)).numpy()


def bne_curve(run: RunData, values: np.ndarray) -> np.ndarray:
    n = n_bidders(run)
    return (n - 1) / n * np.asarray(values, dtype=float)


def _mean_abs(bids: np.ndarray, curve: np.ndarray, scale: float) -> np.ndarray:
    return np.nanmean(np.abs(bids - curve[None, :]), axis=1) / scale


def _fmt(x: np.ndarray) -> str:
    return str(np.round(np.asarray(x, dtype=float), 4).tolist())


def t1_per_seed(run: RunData) -> np.ndarray:
    """Per seed: mean over the learners of mean |bid - v/2| / v_max on the run's range."""
    per_agent = []
    for agent in learners(run):
        values, bids = _bids(run, agent)
        per_agent.append(_mean_abs(bids, bne_curve(run, values), v_max(run)))
    return np.mean(per_agent, axis=0)


def t1_neutral(runs: dict[str, RunData]) -> tuple[list[Estimate], str]:
    out, details = [], []
    for name in ("theory-sym-neutral", "theory-br-neutral"):
        mad = t1_per_seed(runs[name])
        out.append(stats.bootstrap(mad))
        details.append(f"{name}: per-seed mean |bid - v/2| / v_max {_fmt(mad)}")
    return out, "; ".join(details)


def t2_per_seed(run: RunData) -> tuple[np.ndarray, np.ndarray]:
    """Per seed: mean |bid - BR| / v_max and mean |bid - BNE| / v_max on the run's range."""
    agent = learners(run)[0]
    values, bids = _bids(run, agent)
    br = best_response_curve(run, agent, values)
    return _mean_abs(bids, br, v_max(run)), _mean_abs(bids, bne_curve(run, values), v_max(run))


def t2_best_response(runs: dict[str, RunData]) -> tuple[list[Estimate], str]:
    out, details = [], []
    for name in ("theory-br-cpt", "theory-br6-cpt"):
        run = runs[name]
        agent = learners(run)[0]
        to_br, to_bne = t2_per_seed(run)
        out += [stats.bootstrap(to_br), stats.bootstrap(to_bne / np.maximum(to_br, 1e-12))]
        details.append(
            f"{name} ({agent}): per-seed mean |bid - BR| / v_max {_fmt(to_br)}, "
            f"|bid - BNE| / v_max {_fmt(to_bne)}"
        )
    return out, "; ".join(details)


def t3_per_seed(run: RunData) -> np.ndarray:
    """Per seed: the worse bidder's mean |bid - b(v)| / v_max."""
    per_agent = []
    for agent in learners(run):
        values, bids = _bids(run, agent)
        per_agent.append(_mean_abs(bids, equilibrium_curve(run, agent, values), v_max(run)))
    return np.max(per_agent, axis=0)


def t3_equilibrium(runs: dict[str, RunData]) -> tuple[list[Estimate], str]:
    worst = t3_per_seed(runs["theory-sym-cpt"])
    return [
        stats.bootstrap(worst)
    ], f"per-seed max over bidders of mean |bid - b(v)| / v_max {_fmt(worst)}"


def t4_per_seed(run: RunData) -> np.ndarray:
    """Per seed: the smallest over cases of (θ - mid) / ((θ_cpt - θ_ev) / 2)."""
    return _t4_margins(run)[0]


def t4_fourfold(runs: dict[str, RunData]) -> tuple[list[Estimate], str]:
    worst, details = _t4_margins(runs["theory-fourfold"])
    return [stats.bootstrap(worst)], details


def _t4_margins(run: RunData) -> tuple[np.ndarray, str]:
    if run.lottery is None:
        raise KeyError(f"run {run.name!r} has no eval/lottery.csv")
    rows = run.lottery  # seed -> case -> (learned, cpt, ev)
    worst, details = [], []
    for seed in sorted(rows):
        margins = {}
        for case, (learned, cpt, ev) in rows[seed].items():
            margins[case] = (learned - (cpt + ev) / 2) / ((cpt - ev) / 2)
        worst.append(min(margins.values()))
        details.append(f"seed {seed}: " + ", ".join(f"{c} {m:.2f}" for c, m in margins.items()))
    return np.array(worst), "; ".join(details)


def t5_per_seed(run: RunData) -> tuple[np.ndarray, np.ndarray]:
    """Per seed: mean (bid - v/2) and mean |bid - BR| / v_max on the run's range."""
    agent = learners(run)[0]
    values, bids = _bids(run, agent)
    above = np.nanmean(bids - bne_curve(run, values)[None, :], axis=1)
    return above, _mean_abs(bids, best_response_curve(run, agent, values), v_max(run))


def t5_reference_point(runs: dict[str, RunData]) -> tuple[list[Estimate], str]:
    above, to_br = t5_per_seed(runs["theory-br-cpt-ref10"])
    details = f"per-seed mean (bid - v/2) {_fmt(above)}; mean |bid - BR| / v_max {_fmt(to_br)}"
    return [stats.bootstrap(above), stats.bootstrap(to_br)], details


def _policy(run: RunData, agent: str) -> tuple[np.ndarray, np.ndarray]:
    """The gain grid and the agent's learned exposures ``[seeds, rounds, gains]``."""
    if run.policy is None:
        raise KeyError(f"run {run.name!r} has no eval/policy.csv")
    return run.policy["gain"], run.policy[agent]


def casino_policy_curve(run: RunData, agent: str, gains: np.ndarray) -> np.ndarray:
    """θ*[round, gain] of the agent's own parameters under the run's casino rules (zeros for a
    risk-neutral agent: every bet is unfair)."""
    from cptmarl.envs.casino import CasinoConfig

    rules = CasinoConfig(**(run.config.get("env_kwargs") or {}))
    params = agent_params(run, agent)
    if params is None:
        return np.zeros((rules.rounds, len(gains)))
    values = tuple((f.name, getattr(params, f.name)) for f in dataclasses.fields(params) if f.init)
    rule_values = (rules.rounds, rules.p_win, rules.odds, rules.stake)
    return _exact_theta(values, tuple(gains.tolist()), rule_values).copy()


@functools.lru_cache(maxsize=16)
def _exact_theta(params: tuple, gains: tuple, rules: tuple) -> np.ndarray:
    """casino_sophisticated_policy's θ* for CPTParams fields ``params`` (name, value pairs),
    kept per (parameters, grid, rules): Figure 10 and T6 ask for the same one, and each solve
    takes seconds."""
    from cptmarl.cpt import CPTParams
    from cptmarl.theory.casino import casino_sophisticated_policy

    rounds, p_win, odds, stake = rules
    kw = dict(rounds=rounds, p_win=p_win, odds=odds, stake=stake)
    policy = casino_sophisticated_policy(CPTParams(**dict(params)), list(gains), **kw)
    return policy.theta.numpy()


def t6_per_seed(run: RunData) -> np.ndarray:
    """Per seed: mean |θ - θ*| over the grid (θ* = 0 for a risk-neutral agent, so this is
    then its mean exposure)."""
    agent = learners(run)[0]
    gains, theta = _policy(run, agent)
    exact = casino_policy_curve(run, agent, gains)
    return np.nanmean(np.abs(theta - exact[None]), axis=(1, 2))


def t6_casino(runs: dict[str, RunData]) -> tuple[list[Estimate], str]:
    distance = t6_per_seed(runs["theory-casino-cpt"])
    exposure = t6_per_seed(runs["theory-casino-neutral"])
    details = f"per-seed mean |θ - θ*| {_fmt(distance)}; neutral per-seed mean θ {_fmt(exposure)}"
    return [stats.bootstrap(distance), stats.bootstrap(exposure)], details


def build(finding_cls, gt, lt) -> list:
    """The theory findings (``finding_cls`` = ``Finding``)."""
    ours = "(ours, not the paper's) "
    return [
        finding_cls(
            "T1′",
            ours + "distributional risk-neutral bidders learn the Bayes–Nash bid v/2 "
            "(2 bidders: self-play and against a Bayes–Nash bidder)",
            "fig8",
            ("theory-sym-neutral", "theory-br-neutral"),
            (
                (
                    "self-play",
                    "per seed, mean over v in [10, 90] and bidders of |bid - v/2| / v_max",
                    f"< {NEUTRAL_TOLERANCE:g}",
                ),
                (
                    "vs Bayes–Nash",
                    "per seed, mean over v in [10, 90] of |bid - v/2| / v_max",
                    f"< {NEUTRAL_TOLERANCE:g}",
                ),
            ),
            t1_neutral,
            (lt(NEUTRAL_TOLERANCE), lt(NEUTRAL_TOLERANCE)),
        ),
        finding_cls(
            "T2",
            ours + "a TK92 bidder learns its CPT best response to Bayes–Nash bidders",
            "fig8",
            ("theory-br-cpt", "theory-br6-cpt"),
            (
                ("N=2, v in [10, 60]", "per seed, mean |bid - BR| / v_max", f"< {BR_TOLERANCE:g}"),
                (
                    "N=2 closer to BR",
                    "per seed, mean |bid - BNE| / mean |bid - BR|",
                    f"> {BR_CLOSER:g}",
                ),
                ("N=6, v in [65, 90]", "per seed, mean |bid - BR| / v_max", f"< {BR_TOLERANCE:g}"),
                (
                    "N=6 closer to BR",
                    "per seed, mean |bid - BNE| / mean |bid - BR|",
                    f"> {BR_CLOSER:g}",
                ),
            ),
            t2_best_response,
            (lt(BR_TOLERANCE), gt(BR_CLOSER), lt(BR_TOLERANCE), gt(BR_CLOSER)),
        ),
        finding_cls(
            "T3",
            ours + "two TK92 bidders in self-play learn the symmetric CPT equilibrium b(v)",
            "fig8",
            ("theory-sym-cpt",),
            (
                (
                    "distance to b(v)",
                    "per seed, worse bidder's mean over v in [10, 90] of |bid - b(v)| / v_max",
                    f"< {EQUILIBRIUM_TOLERANCE:g}",
                ),
            ),
            t3_equilibrium,
            (lt(EQUILIBRIUM_TOLERANCE),),
        ),
        finding_cls(
            "T4",
            ours + "the fourfold pattern: every lottery case is learned on the CPT side of the "
            "midpoint between the CPT and expected-value optima",
            "fig9",
            ("theory-fourfold",),
            (
                (
                    "CPT side",
                    "per seed, min over cases of (θ - mid) / ((θ_cpt - θ_ev) / 2)",
                    "> 0",
                ),
            ),
            t4_fourfold,
            (gt(0.0),),
        ),
        finding_cls(
            "T5",
            ours + "with reference point 10 a TK92 bidder overbids: its best response to a "
            "Bayes–Nash bidder lies above v/2, and the learner finds it",
            "fig8",
            ("theory-br-cpt-ref10",),
            (
                ("above v/2", "per seed, mean over v in [30, 60] of (bid - v/2)", "> 0"),
                ("distance to BR", "per seed, mean |bid - BR| / v_max", f"< {REF_TOLERANCE:g}"),
            ),
            t5_reference_point,
            (gt(0.0), lt(REF_TOLERANCE)),
        ),
        finding_cls(
            "T6",
            ours + "in the casino (repeated unfair bets) a TK92 agent learns the sophisticated "
            "CPT policy, betting after losses and not after gains; a risk-neutral agent never "
            "bets",
            "fig10",
            ("theory-casino-cpt", "theory-casino-neutral"),
            (
                (
                    "distance to θ*",
                    "per seed, mean over rounds and gains -40..40 of |θ - θ*|",
                    f"< {CASINO_TOLERANCE:g}",
                ),
                (
                    "neutral exposure",
                    "per seed, mean θ over the same grid",
                    f"< {CASINO_NEUTRAL_EXPOSURE:g}",
                ),
            ),
            t6_casino,
            (lt(CASINO_TOLERANCE), lt(CASINO_NEUTRAL_EXPOSURE)),
        ),
    ]
