"""Sweep metrics: one number per seed, read from a finished trial's run directory.

Two kinds of metric names:

* a ``metrics.csv`` column, e.g. ``reward/mean`` or ``env/coverage@end``: per seed, the mean of
  the column over the last tenth of the iterations (``cptmarl.training.results.final_slice``);
* ``bid_shading`` (auction): per seed, ``sum_v bid(v) / sum_v v`` over the values
  ``v = 0 .. v_max`` of the noise-free bid function in ``eval/bids.csv`` (for ``bid = k v`` it is
  ``k``; high values, whose bids decide the auction, weigh more than low ones), averaged over all
  bidders;
  ``bid_shading/cpt`` and ``bid_shading/neutral`` average over the CPT or the risk-neutral
  bidders only, ``bid_shading/<agent>`` is one bidder. Bayes-Nash with N risk-neutral bidders
  gives ``(N-1)/N``. Low values win rarely, so their bids are weakly identified (docs/sweeps.md);
* ``exposure_after_losses`` and ``exposure_after_gains`` (casino): per seed, the mean exposure
  θ of the noise-free policy in ``eval/policy.csv`` over its states with gain so far < 0 (or
  > 0), every round, averaged over the agents (the break-even effect: a TK92 agent bets after
  losses, not after gains).
"""

from __future__ import annotations

import dataclasses
import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from cptmarl.errors import UserError
from cptmarl.training.results import final_slice, read_bids, read_metrics, read_policy

BID_SHADING = "bid_shading"
#: casino metrics read from eval/policy.csv: the sign of the states' gain they average over
POLICY_METRICS = {"exposure_after_losses": -1.0, "exposure_after_gains": 1.0}


def needs_evaluation(metrics: list[str]) -> bool:
    """Whether any metric reads the noise-free evaluation (``eval/bids.csv``, ``policy.csv``)."""
    return any(
        m == BID_SHADING or m.startswith(BID_SHADING + "/") or m in POLICY_METRICS for m in metrics
    )


def _group(metric: str, agents: list[dict[str, Any]]) -> list[str]:
    """The bidders a ``bid_shading[/group]`` metric averages over (empty list: no such group)."""
    names = [a["name"] for a in agents]
    which = metric.partition("/")[2]
    if which == "":
        return names
    if which in ("cpt", "neutral"):
        return [a["name"] for a in agents if a["risk"] == which]
    return [which] if which in names else []


def check_metrics(
    metrics: list[str], columns: set[str], env: str, agents: list[dict], where: str
) -> None:
    """Raise a one-line UserError for the first metric ``where`` (a trial) cannot produce."""
    for m in metrics:
        if m in POLICY_METRICS:
            if env != "casino":
                raise UserError(f"metric {m!r} needs the casino env; {where} trains {env!r}")
        elif needs_evaluation([m]):
            if env != "auction":
                raise UserError(f"metric {m!r} needs the auction env; {where} trains {env!r}")
            if not _group(m, agents):
                names = ", ".join(a["name"] for a in agents)
                raise UserError(
                    f"metric {m!r}: {where} has no such bidder group; use bid_shading, "
                    f"bid_shading/cpt, bid_shading/neutral or bid_shading/<agent> ({names})"
                )
        elif m not in columns:
            known = ", ".join(sorted(columns))
            raise UserError(
                f"unknown metric {m!r} for {where}: not a metrics.csv column ({known}) "
                f"nor {BID_SHADING}[/cpt|/neutral|/<agent>] (auction) nor "
                f"{' or '.join(POLICY_METRICS)} (casino)"
            )


def probe(config) -> tuple[set[str], list[dict[str, Any]]]:
    """The ``metrics.csv`` columns and ``agents.json`` records that ``config`` produces.

    Runs one env step of one env copy (no update) of a shrunk copy of ``config``: it builds the
    env, the risk profiles and the learner, so a bad env option or profile fails here too.
    """
    from cptmarl.training.agent_profiles import describe
    from cptmarl.training.runner import Trainer

    tiny = dataclasses.replace(
        config,
        iterations=1,
        num_envs=1,
        steps_per_iteration=1,
        updates_per_iteration=0,
        batch_size=1,
        buffer_size=1,
        seeds=config.seeds[:1],
        tensorboard=False,
    )
    trainer = Trainer(tiny)
    rows = trainer.run_iteration()
    columns = {k for k in rows[0] if k not in ("iteration", "seed")}
    env = trainer.setup.envs[0]
    agents = describe(trainer.setup.risks, trainer.setup.agent_names, env.obs_dims, env.action_dims)
    return columns, agents


def per_seed(metric: str, run_dir: Path) -> np.ndarray:
    """The metric's value for each seed of the run in ``run_dir`` (``[seeds]``, NaN if none)."""
    run_dir = Path(run_dir)
    if metric in POLICY_METRICS:
        policy = read_policy(run_dir / "eval" / "policy.csv")
        side = np.sign(policy.pop("gain")) == POLICY_METRICS[metric]
        # [agents, seeds]: mean theta over the side's states of every round
        return np.stack([theta[:, :, side].mean(axis=(1, 2)) for theta in policy.values()]).mean(0)
    if needs_evaluation([metric]):
        bids = read_bids(run_dir / "eval" / "bids.csv")
        agents = json.loads((run_dir / "agents.json").read_text(encoding="utf-8"))
        values = bids["value"]
        group = _group(metric, agents)
        # [agents, seeds]: each bidder's summed bids over summed values; then the group mean.
        ratios = np.stack([bids[a].sum(axis=1) / values.sum() for a in group])
        return ratios.mean(axis=0)
    _, _, cols = read_metrics(run_dir / "metrics.csv")
    if metric not in cols:
        raise UserError(f"run {str(run_dir)!r} has no metrics.csv column {metric!r}")
    curve = cols[metric]  # [seeds, T]
    window = curve[:, final_slice(curve.shape[1])]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a seed with only NaN -> NaN
        return np.nanmean(window, axis=1)


def train_seconds(run_dir: Path) -> float:
    """Summed ``wall_s`` of the run's iterations (rollouts + updates, all seeds stacked)."""
    _, _, cols = read_metrics(Path(run_dir) / "metrics.csv")
    wall = cols.get("wall_s")
    return float(np.nansum(wall[0])) if wall is not None else float("nan")
