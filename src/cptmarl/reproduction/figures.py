"""Figures 1-7 of the paper and our figures 8-11, drawn from the runs' own outputs.

Each curve is the mean over seeds with a shaded 95% bootstrap band (``stats.band``).
``make_figure(fig_id, runs, out_dir)`` returns the written paths and a note (empty if complete).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.image as mpimg  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cptmarl.reproduction import findings as fnd  # noqa: E402
from cptmarl.reproduction import stats  # noqa: E402
from cptmarl.reproduction.stats import RunData  # noqa: E402
from cptmarl.training.io import atomic_savefig  # noqa: E402

#: File stem of each figure (``<stem>.png`` and ``<stem>.pdf``).
FIGURE_FILES = {
    "fig1": "fig1_tag_rewards",
    "fig2": "fig2_spread_reward_coverage",
    "fig3": "fig3_observability_coverage",
    "fig4": "fig4_dynamic_rewards",
    "fig5": "fig5_auction_bids",
    "fig6": "fig6_auction_rewards",
    "fig7": "fig7_spread_final_frames",
    "fig8": "fig8_theory_bid_functions",
    "fig9": "fig9_fourfold_pattern",
    "fig10": "fig10_casino_policy",
    "fig11": "fig11_distributional_tag_spread",
}
LABELS = {
    "tag-baseline": "baseline",
    "tag-moderate": "moderate CPT (risk-seeking)",
    "tag-extreme": "extreme CPT (risk-averse)",
    "spread-baseline": "baseline",
    "spread-moderate": "moderate CPT",
    "spread-extreme": "extreme CPT (risk-averse)",
    "spread-pair-baseline": "baseline (neutral pair)",
    "spread-obs-opaque": "RS + RA, opaque",
    "spread-obs-mixed": "RS + RA, transparent",
    "spread-obs-averse": "RA + RA, transparent",
    "spread-dynamic": "dynamic",
    "spread-dynamic-moderate": "dynamic moderate",
    "spread-dynamic-extreme": "dynamic extreme",
}
COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e"]


def _curve(ax, x, matrix, label, color) -> None:
    mean, lo, hi = stats.band(matrix)
    ax.plot(x, mean, color=color, label=label, lw=1.5)
    ax.fill_between(x, lo, hi, color=color, alpha=0.2, lw=0)


def _panel(ax, runs: dict[str, RunData], presets, metric, title, ylabel) -> None:
    for k, p in enumerate(presets):
        if p not in runs:
            continue
        run = runs[p]
        matrix = metric(run)
        _curve(
            ax,
            run.iterations,
            matrix,
            f"{LABELS.get(p.removesuffix(fnd.DISTRIBUTIONAL).removesuffix(fnd.DISTANCE), p)}"
            f" (n={len(run.seeds)})",
            COLORS[k % 5],
        )
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("iteration")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    _legend(ax)


def _legend(ax) -> None:
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)


def _save(fig, out_dir: Path, fig_id: str) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = FIGURE_FILES[fig_id]
    paths = []
    for ext in ("png", "pdf"):
        path = out_dir / f"{stem}.{ext}"
        atomic_savefig(fig, path, dpi=120, bbox_inches="tight")
        paths.append(path)
    plt.close(fig)
    return paths


def _fig1(runs, out_dir):
    presets = ("tag-baseline", "tag-moderate", "tag-extreme")
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    _panel(axes[0], runs, presets, fnd.predator_reward, "Predators' reward", "episode reward")
    _panel(
        axes[1],
        runs,
        presets,
        lambda r: r.group_reward(fnd.prey(r)),
        "Prey's reward",
        "episode reward",
    )
    fig.suptitle("Figure 1 - Simple Tag: baseline vs CPT (mean and 95% bootstrap band over seeds)")
    return _save(fig, out_dir, "fig1"), ""


#: Spread figures' rows: (preset suffix, what the row's runs were trained on).
SPREAD_SETTINGS = (
    (fnd.DISTANCE, "distance reward (the authors' code; decides F3-F5)"),
    (fnd.INDICATOR, "indicator reward (the paper's text)"),
)


def _spread_panels(runs, presets, title):
    """Reward and coverage, one row per reward setting (``presets``: the distance names)."""
    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    for row, (suffix, setting) in zip(axes, SPREAD_SETTINGS, strict=True):
        names = [p.removesuffix(fnd.DISTANCE) + suffix for p in presets]
        reward = lambda r: r.col("reward/mean")  # noqa: E731
        _panel(row[0], runs, names, reward, f"Mean agent reward: {setting}", "reward")
        _panel(row[1], runs, names, fnd.coverage, "Coverage at episode end", "landmarks covered")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def _fig2(runs, out_dir):
    presets = ("spread-baseline", "spread-moderate", "spread-extreme")
    presets = tuple(p + fnd.DISTANCE for p in presets)
    fig = _spread_panels(runs, presets, "Figure 2 - Simple Spread: baseline vs CPT")
    return _save(fig, out_dir, "fig2"), ""


def _fig3(runs, out_dir):
    presets = ("spread-pair-baseline", "spread-obs-opaque", "spread-obs-mixed", "spread-obs-averse")
    presets = tuple(p + fnd.DISTANCE for p in presets)
    fig = _spread_panels(runs, presets, "Figure 3 - Observability of each other's utilities")
    return _save(fig, out_dir, "fig3"), ""


def _fig4(runs, out_dir):
    presets = (
        "spread-pair-baseline",
        "spread-dynamic",
        "spread-dynamic-moderate",
        "spread-dynamic-extreme",
    )
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    _panel(axes[0], runs, presets, lambda r: r.col("reward/mean"), "Mean agent reward", "reward")
    ax = axes[1]
    note = ""
    dyn = runs.get("spread-dynamic")
    drawn = 0
    if dyn is not None:
        for k, agent in enumerate(dyn.agent_names):
            for style, param in (("-", "alpha"), ("--", "lam")):
                col = f"cpt/{agent}/{param}"
                if dyn.has(col):
                    _curve(ax, dyn.iterations, dyn.col(col), f"{agent} {param}", COLORS[k % 5])
                    ax.lines[-1].set_linestyle(style)
                    drawn += 1
    if not drawn:
        note = "no cpt/<agent>/<param> columns in the dynamic run: parameter panel empty"
        ax.text(0.5, 0.5, "no parameter trajectories logged", ha="center", transform=ax.transAxes)
    ax.set_title("Adaptive parameters (spread-dynamic)", fontsize=10)
    ax.set_xlabel("iteration")
    ax.grid(alpha=0.3)
    _legend(ax)
    fig.suptitle("Figure 4 - Dynamic CPT parameters")
    return _save(fig, out_dir, "fig4"), note


def _fig5(runs, out_dir):
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    ax = axes[0]
    note = []
    vmax = 100.0
    n_bidders = 6
    mixed = runs.get("auction-cpt")
    if mixed is not None and mixed.bids is not None:
        b = mixed.bids
        v = b["value"]
        vmax = float(np.max(v))
        n_bidders = len(mixed.agent_names)
        groups = (
            ("CPT bidders", fnd.cpt_agents(mixed), COLORS[1]),
            ("neutral bidders (mixed)", fnd.neutral_agents(mixed), COLORS[0]),
        )
        for label, agents, color in groups:
            if agents:
                _curve(ax, v, fnd.mean_bid(b, agents), label, color)
        hist = axes[1]
        bins = np.linspace(0.0, vmax, fnd.BID_BINS + 1)
        for label, agents, color in groups:
            if agents:
                pooled = np.concatenate([b[a].ravel() for a in agents])
                hist.hist(pooled, bins=bins, alpha=0.5, color=color, label=label, density=True)
        hist.set_title("Distribution of bids over values v ~ U(0, v_max)", fontsize=10)
        hist.set_xlabel("bid")
        hist.set_ylabel("density")
        _legend(hist)
    else:
        note.append("auction-cpt has no bids.csv")
    neutral = runs.get("auction-neutral")
    if neutral is not None and neutral.bids is not None:
        b = neutral.bids
        _curve(
            ax,
            b["value"],
            fnd.mean_bid(b, fnd.neutral_agents(neutral)),
            "all-neutral auction",
            COLORS[2],
        )
    else:
        note.append("auction-neutral has no bids.csv")
    dist = runs.get("auction-cpt-distributional")
    if dist is not None and dist.bids is not None:
        _curve(
            ax,
            dist.bids["value"],
            fnd.mean_bid(dist.bids, fnd.cpt_agents(dist)),
            "CPT bidders, distributional (ours)",
            COLORS[3],
        )
    grid = np.linspace(0.0, vmax, 101)
    ax.plot(grid, fnd.bne_bid(grid, n_bidders), "k:", label=f"Bayes-Nash (N-1)v/N, N={n_bidders}")
    ax.set_title("Learned bid functions (mean, 95% band over seeds)", fontsize=10)
    ax.set_xlabel("value v")
    ax.set_ylabel("bid")
    ax.grid(alpha=0.3)
    _legend(ax)
    fig.suptitle("Figure 5 - First-price auction: CPT vs risk-neutral bids")
    return _save(fig, out_dir, "fig5"), "; ".join(note)


def _fig6(runs, out_dir):
    fig, ax = plt.subplots(1, 1, figsize=(7, 4))
    mixed = runs.get("auction-cpt")
    if mixed is not None:
        cpt, neu = fnd.cpt_agents(mixed), fnd.neutral_agents(mixed)
        if cpt:
            _curve(ax, mixed.iterations, mixed.group_reward(cpt), "CPT bidders", COLORS[1])
        if neu:
            _curve(
                ax, mixed.iterations, mixed.group_reward(neu), "neutral bidders (mixed)", COLORS[0]
            )
    neutral = runs.get("auction-neutral")
    if neutral is not None:
        _curve(ax, neutral.iterations, neutral.col("reward/mean"), "all-neutral auction", COLORS[2])
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("iteration")
    ax.set_ylabel("mean reward per bidder")
    ax.grid(alpha=0.3)
    _legend(ax)
    ax.set_title(
        "Figure 6 - Auction rewards over training (mean, 95% band over seeds)", fontsize=10
    )
    return _save(fig, out_dir, "fig6"), ""


def _fig7(runs, out_dir):
    presets = ("spread-baseline", "spread-extreme")
    seeds = sorted(set().union(*[set(runs[p].frames) for p in presets if p in runs]))[:3]
    rows = max(1, len(seeds))
    fig, axes = plt.subplots(rows, 2, figsize=(8, 4 * rows), squeeze=False)
    missing = []
    for c, p in enumerate(presets):
        for r in range(rows):
            ax = axes[r][c]
            ax.axis("off")
            run = runs.get(p)
            seed = seeds[r] if seeds else None
            if run is not None and seed in run.frames:
                ax.imshow(mpimg.imread(run.frames[seed]))
                ax.set_title(f"{LABELS[p]}, seed {seed}", fontsize=10)
            else:
                missing.append(f"{p} seed {seed}")
                ax.text(0.5, 0.5, "no frame", ha="center", transform=ax.transAxes)
    fig.suptitle("Figure 7 - Simple Spread final frames (trained policies, no noise)")
    note = ("missing frames: " + ", ".join(missing)) if missing else ""
    return _save(fig, out_dir, "fig7"), note


# --------------------------------------------------------------------------- theory (ours)
#: fig8 panels: (preset, title, range of its check); every panel spans the whole value grid.
THEORY_PANELS = (
    ("theory-br-cpt", "TK92 vs 1 Bayes-Nash bidder (T2)"),
    ("theory-br6-cpt", "TK92 vs 5 Bayes-Nash bidders (T2)"),
    ("theory-sym-cpt", "2 TK92 bidders, self-play (T3)"),
    ("theory-br-cpt-ref10", "TK92, reference point 10, vs 1 Bayes-Nash (T5)"),
    ("theory-br-neutral", "neutral vs 1 Bayes-Nash (T1')"),
    ("theory-sym-neutral", "2 neutral bidders, self-play (T1')"),
)


def _theory_curve(run: RunData, agent: str, values: np.ndarray) -> tuple[np.ndarray, str]:
    from cptmarl.reproduction import theory_checks as tc

    cpt = tc.agent_params(run, agent) is not None
    if run.name.startswith("theory-sym"):
        label = "symmetric CPT equilibrium b(v)" if cpt else "Bayes-Nash equilibrium"
        return tc.equilibrium_curve(run, agent, values), label
    label = "best response" if cpt else "Bayes-Nash = best response"
    return tc.best_response_curve(run, agent, values), label


def _fig8(runs, out_dir):
    from cptmarl.reproduction import theory_checks as tc

    fig, axes = plt.subplots(2, 3, figsize=(14, 8))
    note = []
    for ax, (preset, title) in zip(axes.ravel(), THEORY_PANELS, strict=True):
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("value v")
        ax.set_ylabel("bid")
        ax.grid(alpha=0.3)
        run = runs.get(preset)
        if run is None or run.bids is None:
            note.append(f"{preset} not run")
            continue
        values = run.bids["value"]
        agent = tc.learners(run)[0]
        _curve(ax, values, run.bids[agent], f"learned ({agent}, n={len(run.seeds)})", COLORS[1])
        curve, label = _theory_curve(run, agent, values)
        ax.plot(values, curve, "k-", lw=1.2, label=f"theory: {label}")
        ax.plot(values, tc.bne_curve(run, values), "k:", lw=1.0, label="Bayes-Nash (N-1)v/N")
        lo, hi = tc.RANGES[preset]
        ax.axvspan(lo, hi, color="0.85", alpha=0.5, lw=0, label="checked range")
        _legend(ax)
    fig.suptitle(
        "Figure 8 (ours) - learned vs theoretical bid functions (mean, 95% band over seeds)"
    )
    return _save(fig, out_dir, "fig8"), "; ".join(note)


def _fig9(runs, out_dir):
    fig, ax = plt.subplots(figsize=(8, 4))
    run = runs.get("theory-fourfold")
    note = ""
    if run is None or run.lottery is None:
        note = "theory-fourfold not run"
    else:
        cases = list(next(iter(run.lottery.values())))
        x = np.arange(len(cases))
        learned = np.array([[run.lottery[s][c][0] for c in cases] for s in sorted(run.lottery)])
        cpt = [run.lottery[min(run.lottery)][c][1] for c in cases]
        ev = [run.lottery[min(run.lottery)][c][2] for c in cases]
        for row in learned:
            ax.plot(x, row, "o", color=COLORS[1], alpha=0.35, ms=4)
        ax.plot(x, learned.mean(0), "o", color=COLORS[1], ms=8, label="learned (mean; dots: seeds)")
        ax.plot(x, cpt, "k^", ms=9, label="CPT optimum")
        ax.plot(x, ev, "ks", ms=8, mfc="none", label="expected-value optimum")
        ax.set_xticks(x, cases)
    ax.set_ylim(-0.05, 1.05)
    ax.set_ylabel("exposure θ to the risky prospect")
    ax.grid(alpha=0.3)
    _legend(ax)
    ax.set_title("Figure 9 (ours) - the fourfold pattern, learned by TK92 agents", fontsize=10)
    return _save(fig, out_dir, "fig9"), note


def _fig10(runs, out_dir):
    """The casino: learned exposure against the exact sophisticated policy, one panel a round."""
    from cptmarl.reproduction import theory_checks as tc

    cpt, neutral = runs.get("theory-casino-cpt"), runs.get("theory-casino-neutral")
    rounds = 4 if cpt is None or cpt.policy is None else cpt.policy[tc.learners(cpt)[0]].shape[1]
    fig, axes = plt.subplots(1, rounds, figsize=(3.6 * rounds, 3.8), sharey=True)
    axes = np.atleast_1d(axes)
    note = [
        f"{p} not run"
        for p, r in (("theory-casino-cpt", cpt), ("theory-casino-neutral", neutral))
        if r is None or r.policy is None
    ]
    arms = [(r, COLORS[k]) for k, r in ((1, cpt), (0, neutral)) if r is not None and r.policy]
    for t, ax in enumerate(axes):
        for run, color in arms:
            agent = tc.learners(run)[0]
            gains = run.policy["gain"]
            who = "TK92" if tc.agent_params(run, agent) is not None else "neutral"
            _curve(
                ax, gains, run.policy[agent][:, t], f"learned, {who} (n={len(run.seeds)})", color
            )
            exact = tc.casino_policy_curve(run, agent, gains)[t]
            ax.plot(
                gains,
                exact,
                "-" if who == "TK92" else ":",
                color="k",
                lw=1.2,
                label=f"exact θ*, {who}",
            )
        ax.set_title(f"round {t}", fontsize=10)
        ax.set_xlabel("gain so far G_t (endowment included)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("exposure θ")
    axes[0].set_ylim(-0.05, 1.05)
    _legend(axes[0])
    fig.suptitle(
        "Figure 10 (ours) - the casino: learned exposure vs the sophisticated CPT policy "
        "(mean, 95% band over seeds)"
    )
    fig.tight_layout()
    return _save(fig, out_dir, "fig10"), "; ".join(note)


def _fig11(runs, out_dir):
    """Figures 1 and 2's panels for the distributional variant's arms (F1-dist .. F4-dist)."""
    arms = ("baseline", "moderate", "extreme")
    tag = tuple(f"tag-{a}{fnd.DISTRIBUTIONAL}" for a in arms)
    spread = tuple(f"spread-{a}{fnd.DISTANCE}{fnd.DISTRIBUTIONAL}" for a in arms)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    _panel(axes[0], runs, tag, fnd.predator_reward, "Simple Tag: predators' reward", "reward")
    reward = lambda r: r.col("reward/mean")  # noqa: E731
    _panel(axes[1], runs, spread, reward, "Simple Spread: mean agent reward (distance)", "reward")
    _panel(axes[2], runs, spread, fnd.coverage, "Simple Spread: coverage at episode end", "covered")
    fig.suptitle(
        "Figure 11 (ours) - the distributional variant on Tag and Spread: neutral vs CPT agents "
        "(mean and 95% bootstrap band over seeds)"
    )
    fig.tight_layout()
    return _save(fig, out_dir, "fig11"), ""


_MAKERS = {
    "fig1": _fig1,
    "fig2": _fig2,
    "fig3": _fig3,
    "fig4": _fig4,
    "fig5": _fig5,
    "fig6": _fig6,
    "fig7": _fig7,
    "fig8": _fig8,
    "fig9": _fig9,
    "fig10": _fig10,
    "fig11": _fig11,
}


def make_figure(fig_id: str, runs: dict[str, RunData], out_dir: Path) -> tuple[list[Path], str]:
    """Draw one figure from the loaded runs; returns ``(paths, note)``."""
    return _MAKERS[fig_id](runs, Path(out_dir))
