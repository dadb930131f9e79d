"""Players drawn from fitted types of people in the casino (docs/fit.md): how much each type
bets below and above break-even, learned and exact.

After::

    cptmarl fit --format bruhin2010 --data ../shared/data/bruhin2010 --weighting llo \\
        --errors per-subject --mixture 3 --out runs/fit-mix-all
    cptmarl train --config docs/fit/population-casino.yaml --out runs/pop-casino
    cptmarl evaluate runs/pop-casino
    cptmarl verify runs/pop-casino --method exact

run::

    python examples/population_casino.py runs/pop-casino

For each type drawn it prints the mean exposure θ of its players' noise-free policies over the
states of ``eval/policy.csv`` with gain so far below 0 ("after losses") and above 0 ("after
gains"), every round, next to the same means of the sophisticated policy of the type's
parameters (``cptmarl.theory.casino_sophisticated_policy``); T6's statistic, the mean
|θ − θ*| over the grid, per player and seed; and, when ``verify/epsilon.csv`` is there, the
exact deviation gains ε_CE. The figure shows θ against the gain in each round, learned (every
player and seed) and exact.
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
        "learned: mean over the type's players and seeds (min–max over them)"
    )
    members: dict[object, list[dict]] = {}
    for record in run.agents:  # players of one type share its parameters, so its exact policy
        members.setdefault(record.get("population", {}).get("type", record["name"]), []).append(
            record
        )
    curves = {}
    for kind, records in sorted(members.items(), key=lambda item: str(item[0])):
        names = [r["name"] for r in records]
        theta = np.concatenate([run.policy[n] for n in names])  # [players * seeds, rounds, gains]
        exact = theory_checks.casino_policy_curve(run, names[0], gains)  # [rounds, gains]
        share = records[0].get("population", {}).get("share")
        label = f"type {kind}" + (f" (share {share:.2f})" if share is not None else "")
        distance = np.abs(theta - exact[None]).mean(axis=(1, 2))
        print(f"  {label}: {', '.join(names)}")
        print(
            f"    after losses: learned {_span(theta[:, :, below].mean(axis=(1, 2)))}, "
            f"exact {exact[:, below].mean():.3f}"
        )
        print(
            f"    after gains:  learned {_span(theta[:, :, above].mean(axis=(1, 2)))}, "
            f"exact {exact[:, above].mean():.3f}"
        )
        print(f"    mean |θ − θ*| per player and seed: {_span(distance)}")
        eps = np.array([r["epsilon_ce"] for n in names for r in epsilon.get(n, [])])
        if eps.size:
            print(f"    exact ε_CE per player and seed: {_span(eps)}")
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
    fig.suptitle(
        "learned exposure (each player and seed, blue) and the sophisticated policy (dashed)",
        size=8,
    )
    fig.tight_layout()
    out = args.out or args.run / "population_casino.png"
    fig.savefig(out, dpi=110)
    print(f"written {out}")


if __name__ == "__main__":
    main()
