"""Calibration of ``cptmarl verify --method learned`` in the casino, against an exact answer.

A casino player judged by the mean is time-consistent, so its exact whole-episode ε is known
(``cptmarl.verify.exact_casino.episode_epsilon_mean_judge``): the expected money its bets lose
against the best plan. This script trains ``theory-casino-neutral`` briefly (its actors still
bet a lot on some seeds, little on others), learns best responses for every seed exactly as
``verify --method learned`` does, and puts the estimate and its CI beside the exact ε against
the best plan the actors can express (exposures within their ``preact_limit``) and against the
whole [0, 1].

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/verify_casino.py

writes benchmarks/results/verify-casino.md.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import torch
from harness import cpu_model, write_results

from cptmarl.cpt import CPTParams
from cptmarl.training.config import load_config
from cptmarl.training.evaluate import load_trained
from cptmarl.training.runner import train
from cptmarl.verify.exact_casino import (
    actor_exposures,
    episode_epsilon_mean_judge,
    learner_exposure,
)
from cptmarl.verify.learned import learned_epsilon


def calibrate(seeds: list[int], iterations: int, br_iterations: int, episodes: int, tmp: Path):
    """Rows (seed, exact over [0, 1], exact within the actors' range, the learned LearnedEpsilon)
    and the best responses' wall time."""
    run = tmp / "run"
    overrides = {"iterations": iterations, "seeds": seeds, "compile": False, "threads": 1}
    train(load_config("theory-casino-neutral", overrides=overrides), run, progress=False)
    config, setup, _ = load_trained(run)
    rules = setup.envs[0].config
    kw = dict(
        rounds=rules.rounds,
        p_win=rules.p_win,
        odds=rules.odds,
        stake=rules.stake,
        gamma=config.gamma,
    )
    exposure = learner_exposure(setup.learner, 0, rules.rounds, rules.gain_scale)
    whole = episode_epsilon_mean_judge(exposure, rules.start_gain, **kw)
    reach = episode_epsilon_mean_judge(
        exposure, rules.start_gain, exposures=actor_exposures(config.preact_limit), **kw
    )
    start = time.perf_counter()
    learned = learned_epsilon(
        run, config, 0, CPTParams.risk_neutral(), br_iterations, 2, print, episodes=episodes
    )
    wall = time.perf_counter() - start
    return list(zip(seeds, whole.tolist(), reach.tolist(), learned, strict=True)), wall


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--iterations", type=int, default=2, help="the judged run's")
    ap.add_argument("--br-iterations", type=int, default=30)
    ap.add_argument("--episodes", type=int, default=20_000, help="held-out, per set and seed")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/verify-casino.md"))
    args = ap.parse_args()
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        rows, wall = calibrate(
            list(range(args.seeds)), args.iterations, args.br_iterations, args.episodes, Path(tmp)
        )
    inside = sum(r.ci[0] <= reach <= r.ci[1] for _, _, reach, r in rows)
    lines = [
        "# `verify --method learned` in the casino, against the exact ε",
        "",
        "Command (from the repository root):",
        "",
        "    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/verify_casino.py",
        "",
        f"Machine: {cpu_model()}; torch {torch.__version__}. "
        f"Run: `theory-casino-neutral`, {args.seeds} seeds, {args.iterations} iterations (its "
        f"actors still bet). Best responses: {args.br_iterations} iterations, 2 fresh + 1 "
        f"warm-started per seed, {args.episodes} held-out episodes per set; {wall:.0f} s.",
        "",
        "Judged by the mean, a casino player is time-consistent, and its exact whole-episode ε "
        "is the money its bets lose on average against the best plan (never to bet; "
        "`cptmarl.verify.exact_casino.episode_epsilon_mean_judge`). The actors reach exposures "
        "within their `preact_limit` only (2: [0.018, 0.982]), so no trained best response "
        "bets less than 1.8% of the stake: the learned ε estimates the exact ε against that "
        "range.",
        "",
        "| seed | exact ε, bets in [0, 1] | exact ε, the actors' range | learned ε [95% CI] "
        "| best candidate | exact outside the CI by |",
        "|---:|---:|---:|---|---|---:|",
    ]
    for seed, whole, reach, r in rows:
        ok = f"{max(r.ci[0] - reach, reach - r.ci[1], 0.0):.4f}"
        lines.append(
            f"| {seed} | {whole:.4f} | {reach:.4f} | {r.epsilon:.4f} "
            f"[{r.ci[0]:.4f}, {r.ci[1]:.4f}] | {r.best_candidate} | {ok} |"
        )
    worst = max(max(r.ci[0] - reach, reach - r.ci[1], 0.0) for _, _, reach, r in rows)
    lines += [
        "",
        f"The exact ε lies inside the learned CI on {inside} of {len(rows)} seeds, and at most "
        f"{worst:.4f} outside it. The range is a penalty's (`preact_limit`), not a wall: a "
        "policy or a best response may end slightly beyond it, by about that much.",
    ]
    write_results(args.out, lines)
    return 0


if __name__ == "__main__":
    sys.exit(main())
