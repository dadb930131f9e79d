"""What a reproduction runs: the figures with the presets each needs, and the budget profiles.

Plain data, imported by the pipeline (``reproduce``) and the report.
"""

from __future__ import annotations

from typing import Any

#: Figure id -> (what it shows, presets it needs). Figures 5 and 6 share the auction runs.
EXPERIMENTS: dict[str, tuple[str, tuple[str, ...]]] = {
    "fig1": (
        "Simple Tag: baseline vs moderate vs extreme CPT",
        ("tag-baseline", "tag-moderate", "tag-extreme"),
    ),
    "fig2": (
        "Simple Spread: baseline vs moderate vs extreme CPT (distance reward; indicator below)",
        (
            "spread-baseline-distance",
            "spread-moderate-distance",
            "spread-extreme-distance",
            "spread-baseline",
            "spread-moderate",
            "spread-extreme",
        ),
    ),
    "fig3": (
        "Observability: opaque vs transparent risk-seeking + risk-averse pair, risk-averse pair "
        "(distance reward; indicator below)",
        (
            "spread-pair-baseline-distance",
            "spread-obs-opaque-distance",
            "spread-obs-mixed-distance",
            "spread-obs-averse-distance",
            "spread-pair-baseline",
            "spread-obs-opaque",
            "spread-obs-mixed",
            "spread-obs-averse",
        ),
    ),
    "fig4": (
        "Dynamic CPT parameters vs baseline",
        (
            "spread-pair-baseline",
            "spread-dynamic",
            "spread-dynamic-moderate",
            "spread-dynamic-extreme",
        ),
    ),
    "fig5": (
        "Auction: learned bid functions and bid distribution (+ our distributional arm)",
        ("auction-cpt", "auction-neutral", "auction-cpt-distributional"),
    ),
    "fig6": (
        "Auction: CPT vs neutral bidders' rewards over training (+ our distributional arm)",
        ("auction-cpt", "auction-neutral", "auction-cpt-distributional"),
    ),
    "fig7": (
        "Simple Spread final frames: baseline vs extreme CPT",
        ("spread-baseline", "spread-extreme"),
    ),
    "fig8": (
        "Theory checks (ours): learned vs theoretical bid functions, distributional variant",
        (
            "theory-br-cpt",
            "theory-br6-cpt",
            "theory-sym-cpt",
            "theory-br-cpt-ref10",
            "theory-br-neutral",
            "theory-sym-neutral",
        ),
    ),
    "fig9": ("Theory check (ours): the fourfold pattern", ("theory-fourfold",)),
    "fig10": (
        "Theory check (ours): the casino, learned exposure vs the sophisticated CPT policy",
        ("theory-casino-cpt", "theory-casino-neutral"),
    ),
    "fig11": (
        "Simple Tag and Spread with the distributional variant (ours)",
        (
            "tag-baseline-distributional",
            "tag-moderate-distributional",
            "tag-extreme-distributional",
            "spread-baseline-distance-distributional",
            "spread-moderate-distance-distributional",
            "spread-extreme-distance-distributional",
        ),
    ),
}
#: Runs whose evaluation renders final frames (Figure 7).
RENDERED = ("spread-baseline", "spread-extreme")

# Profiles: overrides applied over every preset, by kind of run ("all" first, then the kind,
# then the preset's own name; theory presets, ours, get only the "theory" overrides and their
# own: their budgets are part of the check). "theory_seeds" (default: "seeds") is the seed
# count of the theory presets. quick: the whole reproduction in <= 3 minutes on 2 CPU cores;
# paper: the preset budgets (the authors'); tiny: seconds, for the CI smoke test. Same code
# path for all three. "skip_figures": figures left out of the profile's default selection
# (``--only`` still runs them).
PROFILES: dict[str, dict[str, Any]] = {
    "paper": {
        "description": "the authors' budgets (preset values): 10 envs x 100 steps per iteration, "
        "100-200 iterations, 100 updates x batch 128 (auction 200 iterations, 42 x 256)",
        "seeds": 5,
        # T2's per-seed spread needs 10 to decide a 1.5% tolerance (issue 9: "10 if the time
        # allows"); the paper's runs stay at 5, which the 2-core time does not allow doubling
        "theory_seeds": 10,
        "eval_episodes": 10,
        "overrides": {},
    },
    "quick": {
        "description": "short runs (20-30 iterations of 8 envs x 25 steps, 20 updates x batch "
        "128, 3 seeds; theory checks 20 iterations, T5's 75) to check the pipeline and see "
        "trends in about 3 minutes on 2 cores; far below the paper's budget",
        "seeds": 3,
        "eval_episodes": 5,
        # six more Tag/Spread runs would not fit the 3 minutes
        "skip_figures": ("fig11",),
        "overrides": {
            "all": {
                "iterations": 20,
                "num_envs": 8,
                "steps_per_iteration": 25,
                "updates_per_iteration": 20,
                "batch_size": 128,
                "buffer_size": 20000,
                "checkpoint_every": 10,
                # short runs do not earn back a compile (10-40 s)
                "compile": False,
            },
            "mpe": {"env_kwargs": {"max_steps": 25}},
            "dynamic": {"iterations": 30, "adaptive": {"freeze_iterations": 10, "update_every": 5}},
            "auction": {"iterations": 20},
            # theory presets carry budgets of their own; "all" does not apply to them
            # one thread per run, 2 jobs at once
            "theory": {
                "iterations": 20,
                "updates_per_iteration": 25,
                "hidden": [128, 128],
                "compile": False,
                "threads": 1,
                # the presets' critic-only start, 10% of the run as there (10 of 100)
                "actor_warmup": 2,
            },
            # one theory check that holds in the demo on every seed with a margin (each seed
            # at most 0.8x the tolerance): T5 at 75 iterations x 40 updates x batch 128 from 32
            # envs (the preset had 64 when this was chosen; it has 256 now). Per seed, % of
            # v_max from the best response (tolerance 2%): seeds 0-2 0.59, 0.64, 1.06 and 3-5
            # 1.26, 1.41, 1.49; with 64 envs 1.21, 1.37, 1.89 and 0.89, 0.97, 2.37. Missed: 60
            # x 40 from 32 envs (2.95), 60 x 30 x batch 256 (4.24), 100 x 30 (2.19), 90 x 40
            # (1.87); 75 x 40 x 256 (1.30) cost 1.2x. No second check fits the 3 minutes
            # (docs/reproduction.md, "The quick profile")
            "theory-br-cpt-ref10": {
                "iterations": 75,
                "updates_per_iteration": 40,
                "batch_size": 128,
                "num_envs": 32,
                "actor_warmup": 8,
                # the second half averaged, as measured above (the preset now averages 40%)
                "average_actor_from": 0.5,
            },
            # the lottery agents' own width (the 128 above is for the bidders)
            "theory-fourfold": {"hidden": [64, 64], "actor_warmup": 4},  # its preset's 20%
            "theory-casino-cpt": {"hidden": [64, 64], "actor_warmup": 0},  # as its preset
            "theory-casino-neutral": {"hidden": [64, 64], "actor_warmup": 0},
        },
    },
    "tiny": {
        "description": "smoke-test budget (seconds): 2 iterations x 1 env x 5 steps, "
        "2 updates x batch 8",
        "seeds": 2,
        "eval_episodes": 1,
        "skip_figures": ("fig11",),
        "overrides": {
            "all": {
                "iterations": 2,
                "num_envs": 1,
                "steps_per_iteration": 5,
                "updates_per_iteration": 2,
                "batch_size": 8,
                "buffer_size": 1000,
                "hidden": [16, 16],
                "checkpoint_every": 1,
                "compile": False,
            },
            "mpe": {"env_kwargs": {"max_steps": 5}},
            "dynamic": {"iterations": 3, "adaptive": {"freeze_iterations": 1, "update_every": 1}},
            "theory": {
                "iterations": 2,
                "num_envs": 4,
                "steps_per_iteration": 2,
                "updates_per_iteration": 2,
                "batch_size": 8,
                "buffer_size": 1000,
                "hidden": [16, 16],
                "n_quantiles": 8,
                "checkpoint_every": 1,
                "compile": False,
                "threads": 1,
                "actor_warmup": 0,
            },
        },
    },
}
