"""Six bidders drawn from fitted types of people (docs/fit.md): each type's learned bids next to
its CPT best response to the others' learned bids, and the auction's revenue next to
Bayes-Nash.

After::

    cptmarl fit --format bruhin2010 --data ../shared/data/bruhin2010 --weighting llo \\
        --errors per-subject --mixture 3 --out runs/fit-mix-all
    cptmarl train --config docs/fit/population-auction.yaml --out runs/pop-auction
    cptmarl evaluate runs/pop-auction

run::

    python examples/population_auction.py runs/pop-auction

For each type drawn, the best response is ``cptmarl.theory.best_response`` against opponents
who bid ``s * v``, ``s`` the least-squares slope (through 0) of the other agents' learned bids
over v in [LOW, HIGH]; the statistic is the mean |bid - BR| / v_max over that range. Revenue is
the mean winning bid over 200,000 simulated auctions (values uniform on [0, v_max], each
bidder bidding its learned curve, interpolated); Bayes-Nash revenue is
``(n - 1) / (n + 1) * v_max``.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

from cptmarl.cpt import CPTParams
from cptmarl.theory import bayes_nash_bid, best_response

LOW, HIGH = 30.0, 90.0  # values that win often enough among six bidders to shape the bid


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="the trained and evaluated run directory")
    parser.add_argument("--out", type=Path, default=None, help="figure (default RUN/...png)")
    args = parser.parse_args()
    agents = json.loads((args.run / "agents.json").read_text())
    n = len(agents)
    v_max = 100.0
    with (args.run / "eval" / "bids.csv").open() as f:
        rows = list(csv.DictReader(f))
    values = np.array(sorted({float(r["value"]) for r in rows}))
    bids = {a["name"]: np.zeros(len(values)) for a in agents}
    counts = {a["name"]: np.zeros(len(values)) for a in agents}
    for r in rows:
        k = np.searchsorted(values, float(r["value"]))
        bids[r["agent"]][k] += float(r["bid"])
        counts[r["agent"]][k] += 1
    bids = {k: v / np.maximum(counts[k], 1) for k, v in bids.items()}  # mean over seeds
    inside = (values >= LOW) & (values <= HIGH)
    print(f"{n} bidders; mean |bid - BR| / v_max over v in [{LOW:g}, {HIGH:g}]:")
    by_type: dict[int, list[str]] = {}
    for a in agents:
        by_type.setdefault(a["population"]["type"], []).append(a["name"])
    curves = {}
    for t, names in sorted(by_type.items()):
        p = agents[[a["name"] for a in agents].index(names[0])]["params"]
        keys = ("alpha", "beta", "lam", "gamma", "delta", "weighting", "elevation_gain")
        params = CPTParams(**{k: p[k] for k in keys}, elevation_loss=p["elevation_loss"])
        others = [a["name"] for a in agents if a["name"] not in names] or names[1:]
        v, b = values[inside], np.concatenate([bids[o][inside] for o in others])
        slope = float(
            (np.tile(v, len(others)) @ b) / (np.tile(v, len(others)) @ np.tile(v, len(others)))
        )
        br = best_response(values, params, n - 1, opponent_slope=slope, v_max=v_max).bid.numpy()
        learned = np.mean([bids[m] for m in names], axis=0)
        gap = np.abs(learned[inside] - br[inside]).mean() / v_max
        bne = bayes_nash_bid(values, n, v_max).numpy()
        gap_bne = np.abs(learned[inside] - bne[inside]).mean() / v_max
        print(
            f"  type {t} ({len(names)} bidders: {', '.join(names)}; gamma+ {params.gamma:.3f}):"
            f" vs BR {100 * gap:.2f}%, vs Bayes-Nash {100 * gap_bne:.2f}% (others' slope"
            f" {slope:.3f})"
        )
        curves[t] = (learned, br)
    rng = np.random.default_rng(0)
    draws = rng.uniform(0, v_max, size=(200_000, n))
    offered = np.stack(
        [np.interp(draws[:, j], values, bids[a["name"]]) for j, a in enumerate(agents)], axis=1
    )
    revenue = float(offered.max(1).mean())
    bne_revenue = (n - 1) / (n + 1) * v_max
    print(
        f"revenue {revenue:.2f} against Bayes-Nash {bne_revenue:.2f} ({revenue / bne_revenue:.3f}x)"
    )
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    colors = ["#1f77b4", "#ff7f0e", "#2ca02c"]
    for t, (learned, br) in curves.items():
        c = colors[(t - 1) % len(colors)]
        ax.plot(values, learned, color=c, label=f"type {t}: learned ({len(by_type[t])} bidders)")
        ax.plot(values, br, color=c, ls=":", label=f"type {t}: best response")
    ax.plot(
        values, bayes_nash_bid(values, n, v_max).numpy(), color="0.4", ls="--", label="Bayes-Nash"
    )
    ax.axvspan(LOW, HIGH, color="0.93", zorder=0)
    ax.set_xlabel("value v")
    ax.set_ylabel("bid")
    ax.set_title(
        f"{n} bidders drawn from 3 fitted types; revenue {revenue:.1f} (BNE {bne_revenue:.1f})",
        fontsize=9,
    )
    ax.legend(fontsize=7)
    fig.tight_layout()
    out = args.out or args.run / "population_auction.png"
    fig.savefig(out, dpi=110)
    print(f"written {out}")


if __name__ == "__main__":
    main()
