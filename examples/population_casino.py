"""Players of each fitted type of people in the casino (docs/fit.md): how much each type bets
below and above break-even, learned and exact.

After::

    cptmarl fit --format bruhin2010 --data ../shared/data/bruhin2010 --weighting llo \\
        --errors per-subject --mixture 3 --out runs/fit-mix-all
    cptmarl train --config docs/fit/population-casino.yaml --out runs/pop-casino
    cptmarl evaluate runs/pop-casino
    cptmarl verify runs/pop-casino --method exact

run::

    python examples/population_casino.py runs/pop-casino

For each player (one type each) it prints the mean exposure θ of its noise-free policy over the
states of ``eval/policy.csv`` with gain so far below 0 ("after losses") and above 0 ("after
gains"), every round, next to the same means of the sophisticated policy of the player's own
parameters (``cptmarl.theory.casino_sophisticated_policy``); T6's statistic, the mean
|θ − θ*| over the grid, per seed; and, when ``verify/epsilon.csv`` is there, each seed's exact
deviation gain ε_CE. The figure shows θ against the gain in each round, learned (every seed)
and exact.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from cptmarl.reproduction import theory_checks
from cptmarl.reproduction.stats import load_run
from cptmarl.verify import read_epsilon


def _span(x: np.ndarray) -> str:
    return f"{np.mean(x):.3f} ({np.min(x):.3f}–{np.max(x):.3f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="the trained and evaluated run directory")
    parser.add_argument("--out", type=Path, default=None, help="figure (default RUN/...png)")
    args = parser.parse_args()
    run = load_run(args.run)
    if run.policy is None:
        raise SystemExit(f"{args.run} has no eval/policy.csv: run `cptmarl evaluate {args.run}`")
    gains = run.policy["gain"]
    below, above = gains < 0, gains > 0
    epsilon = read_epsilon(args.run, method="exact")
    print(
        "mean exposure θ after losses (gain < 0) / after gains (gain > 0), every round; "
        "learned: mean over seeds (min–max)"
    )
    curves = {}
    for record in run.agents:
        name = record["name"]
        theta = run.policy[name]  # [seeds, rounds, gains]
        exact = theory_checks.casino_policy_curve(run, name, gains)  # [rounds, gains]
        kind = record.get("population", {}).get("type", "-")
        share = record.get("population", {}).get("share")
        label = f"type {kind}" + (f" (share {share:.2f})" if share is not None else "")
        distance = np.abs(theta - exact[None]).mean(axis=(1, 2))
        print(f"  {name}, {label}:")
        print(
            f"    after losses: learned {_span(theta[:, :, below].mean(axis=(1, 2)))}, "
            f"exact {exact[:, below].mean():.3f}"
        )
        print(
            f"    after gains:  learned {_span(theta[:, :, above].mean(axis=(1, 2)))}, "
            f"exact {exact[:, above].mean():.3f}"
        )
        print(f"    mean |θ − θ*| per seed: {', '.join(f'{d:.3f}' for d in distance)}")
        if name in epsilon:
            eps = ", ".join(f"{r['epsilon_ce']:.3f}" for r in epsilon[name])
            print(f"    exact ε_CE per seed: {eps}")
        curves[label] = (theta, exact)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rounds = next(iter(curves.values()))[1].shape[0]
    fig, axes = plt.subplots(
        len(curves), rounds, figsize=(2.4 * rounds, 2.0 * len(curves)), sharex=True, sharey=True
    )
    axes = np.atleast_2d(axes)
    for i, (label, (theta, exact)) in enumerate(curves.items()):
        for t in range(rounds):
            ax = axes[i, t]
            for s in range(theta.shape[0]):
                ax.plot(gains, theta[s, t], color="#1f77b4", alpha=0.35, lw=0.8)
            ax.plot(gains, exact[t], color="k", ls="--", lw=1.2)
            ax.axvline(0.0, color="0.8", lw=0.6, zorder=0)
            if i == 0:
                ax.set_title(f"round {t}", fontsize=8)
            if t == 0:
                ax.set_ylabel(f"{label}\nθ", fontsize=7)
            if i == len(curves) - 1:
                ax.set_xlabel("gain so far", fontsize=7)
            ax.tick_params(labelsize=6)
    fig.suptitle("learned exposure (each seed, blue) and the sophisticated policy (dashed)", size=8)
    fig.tight_layout()
    out = args.out or args.run / "population_casino.png"
    fig.savefig(out, dpi=110)
    print(f"written {out}")


if __name__ == "__main__":
    main()
