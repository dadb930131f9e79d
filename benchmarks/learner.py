"""Learner speed: stacked CPT-MADDPG vs a per-agent Python loop, and a paper-scale run.

    python benchmarks/learner.py                 # everything (takes a few minutes)
    python benchmarks/learner.py --skip-run      # only the update micro-benchmark

Writes benchmarks/results/learner.md. Targets (2 cores): stacked >= 1.2x the loop at batch 1024;
5 stacked seeds <= 0.8x the time per seed-update of one seed; a distributional update <= 1.5x a
cpt update; an update at batch 128 within 1.5x of the time its matmuls take alone (the GEMMs of
its forward and backward passes, recorded from the update itself and replayed in isolation:
benchmarks/gemm_replay.py); a paper-scale Simple Spread run
(200 iterations x (1000 frames + 100 updates at batch 128)) <= 120 s for one seed.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from gemm_replay import record_matmuls, replay_pass  # noqa: E402
from harness import (  # noqa: E402
    cpu_model,
    interleaved_best_of,
    interleaved_rounds,
    paired_ratio,
    write_results,
)
from loop_maddpg import LoopMADDPG  # noqa: E402

from cptmarl.agents.distributional import DistributionalCPTMADDPG  # noqa: E402
from cptmarl.agents.maddpg import CPTMADDPG, LearnerSpec  # noqa: E402
from cptmarl.agents.replay import Batch  # noqa: E402
from cptmarl.agents.risk import AgentRisk, build_profiles  # noqa: E402
from cptmarl.cpt import CPTParams  # noqa: E402
from cptmarl.training.allocator import keep_freed_memory  # noqa: E402

N, D, A = 3, 14, 2  # our Simple Spread with 3 agents: 14 observations, 2 actions each


def random_batch(S: int, B: int, g: torch.Generator) -> Batch:
    term = torch.rand(S, B, generator=g) < 0.01
    return Batch(
        torch.randn(S, B, N, D, generator=g),
        torch.rand(S, B, N, A, generator=g) * 2 - 1,
        torch.randn(S, B, N, generator=g),
        torch.randn(S, B, N, D, generator=g),
        term,
        term,
        torch.randn(S, B, N, generator=g),
    )


def time_it(fn, repeats: int, warmup: int = 5) -> float:
    for _ in range(warmup):
        fn()
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - t0) / repeats


def make_learner(S: int, variant: str, **spec_kw) -> CPTMADDPG:
    # CPT variants with TK92 agents (their CPT pieces run); maddpg with neutral ones
    risks = [AgentRisk(None if variant == "maddpg" else CPTParams.tk92())] * N
    spec = LearnerSpec(
        n_seeds=S, obs_dims=(D,) * N, action_dims=(A,) * N, variant=variant, **spec_kw
    )
    cls = DistributionalCPTMADDPG if variant == "distributional" else CPTMADDPG
    return cls(
        spec,
        build_profiles(risks, S, torch.ones(N, N)),
        [torch.Generator().manual_seed(s) for s in range(S)],
    )


def stacked_update_s(S: int, B: int, variant: str, repeats: int, **spec_kw) -> float:
    learner = make_learner(S, variant, **spec_kw)
    batch = random_batch(S, B, torch.Generator().manual_seed(0))
    return time_it(lambda: learner.update(batch), repeats)


#: The arms of the matmul-limit table: (label, variant, extra LearnerSpec fields, whether a
#: compile: true row follows).
LIMIT_ARMS = (
    ("maddpg", "maddpg", {}, True),
    ("cpt", "cpt", {}, True),
    ("distributional, 64 quantiles", "distributional", {}, True),
    ("distributional, mixture of 8", "distributional", {"distribution": "mixture"}, True),
)

#: Interleaved rounds per arm of the ratio table and of the matmul-limit table
RATIO_ROUNDS, LIMIT_ROUNDS = 6, 5

#: The distributional arms of the ratio table against a cpt update: (label, LearnerSpec fields)
DISTRIBUTIONAL_ARMS = (
    ("quantile (64 atoms)", {}),
    ("mixture of 8", {"distribution": "mixture"}),
)


def ratio_rows(batches: tuple[int, ...], threads: tuple[int, ...], repeats: int) -> list[str]:
    """Distributional updates against a cpt update (TK92, 1 seed), eager and compiled, in
    interleaved rounds so that the machine's drift hits every arm alike: the best rounds and
    the median of the rounds' paired ratios, which the target is judged on."""
    rows = []
    for n_threads in threads:
        torch.set_num_threads(n_threads)
        for B in batches:
            batch = random_batch(1, B, torch.Generator().manual_seed(0))
            for compile in (False, True):
                arms = {"cpt": make_learner(1, "cpt", compile=compile)}
                for label, kw in DISTRIBUTIONAL_ARMS:
                    arms[label] = make_learner(1, "distributional", compile=compile, **kw)
                fns = [lambda lrn=lrn, b=batch: lrn.update(b) for lrn in arms.values()]
                rounds = dict(
                    zip(arms, interleaved_rounds(fns, repeats, RATIO_ROUNDS), strict=True)
                )
                cpt = rounds["cpt"]
                for label, _ in DISTRIBUTIONAL_ARMS:
                    best = min(rounds[label]) / min(cpt)
                    paired = paired_ratio(rounds[label], cpt)
                    rows.append(
                        f"| {label} | {B} | {n_threads} | {'compiled' if compile else 'eager'} "
                        f"| {min(cpt) * 1e3:.2f} | {min(rounds[label]) * 1e3:.2f} | {best:.2f}x "
                        f"| {paired:.2f}x | {'met' if paired <= 1.5 else 'missed'} |"
                    )
                    print(rows[-1], flush=True)
    return rows


def _with_adam(learner: CPTMADDPG, **adam_kw) -> CPTMADDPG:
    spec = learner.spec
    learner.actor_opt = torch.optim.Adam(learner.actor.parameters(), spec.lr_actor, **adam_kw)
    learner.critic_opt = torch.optim.Adam(learner.critic.parameters(), spec.lr_critic, **adam_kw)
    return learner


def _with_inductor(learner: CPTMADDPG, options: dict) -> CPTMADDPG:
    """``learner`` whose compiled update uses other inductor ``options`` (it is a cached
    property: setting the instance's entry first replaces what it would build)."""
    learner.__dict__["_compiled_update"] = torch.compile(
        learner._no_grad_update, fullgraph=True, dynamic=False, options=options
    )
    return learner


def lever_rows(B: int, repeats: int) -> list[str]:
    """Levers tried on the cpt update (1 seed), each against today's learner, interleaved."""
    batch = random_batch(1, B, torch.Generator().manual_seed(0))
    arms = {
        "as shipped (fused Adam)": lambda: make_learner(1, "cpt").update,
        "Adam, for-loop (torch's CPU default)": lambda: (
            _with_adam(make_learner(1, "cpt"), foreach=False).update
        ),
        "Adam, foreach": lambda: _with_adam(make_learner(1, "cpt"), foreach=True).update,
        "torch.compile(update), inductor": lambda: torch.compile(make_learner(1, "cpt").update),
        "compile: true (one graph: torch.func gradients, Adam on tensors)": lambda: (
            make_learner(1, "cpt", compile=True).update
        ),
        "compile: true with inductor's Python wrapper (no cpp_wrapper)": lambda: (
            _with_inductor(make_learner(1, "cpt", compile=True), {}).update
        ),
        "compile: true + max-autotune (inductor's C++ GEMM templates)": lambda: (
            _with_inductor(
                make_learner(1, "cpt", compile=True),
                {
                    "cpp_wrapper": True,
                    "max_autotune": True,
                    "max_autotune_gemm_backends": "CPP,ATEN",
                },
            ).update
        ),
    }
    first_call: dict[str, float] = {}
    updates = {}
    for name, build in arms.items():
        updates[name] = build()
        t0 = time.perf_counter()
        updates[name](batch)
        first_call[name] = time.perf_counter() - t0
    fns = [lambda fn=fn: fn(batch) for fn in updates.values()]
    best = dict(zip(updates, interleaved_best_of(fns, repeats, rounds=3), strict=True))
    base = best["as shipped (fused Adam)"]
    rows = []
    for name in arms:
        t = best[name]
        rows.append(
            f"| {name} | {torch.get_num_threads()} | {t * 1e3:.2f} | {t / base:.2f} | "
            f"{first_call[name]:.1f} |"
        )
        print(rows[-1], flush=True)
    return rows


def matmul_limit_rows(B: int, repeats: int) -> list[str]:
    """Per arm: the update's time, its matmuls' time alone, their ratio, op count and GFLOP/s.

    The update and its matmuls' replay are timed in interleaved rounds: the best rounds, and
    the median of the rounds' paired ratios, which the target is judged on. A ``compile: true``
    row reuses its eager arm's matmuls: the same GEMMs, which inductor calls as external
    kernels that a dispatch mode cannot see."""
    rows = []
    for label, variant, kw, compiled_row in LIMIT_ARMS:
        learner = make_learner(1, variant, **kw)
        batch = random_batch(1, B, torch.Generator().manual_seed(0))
        for _ in range(5):  # Adam's state exists before recording
            learner.update(batch)
        calls, n_ops = record_matmuls(lambda learner=learner, batch=batch: learner.update(batch))
        gflop = sum(c.flops for c in calls) / 1e9
        arms = [(label, learner, f"{len(calls)} / {n_ops}")]
        if compiled_row:
            comp = make_learner(1, variant, compile=True, **kw)
            for _ in range(5):  # the first call compiles
                comp.update(batch)
            arms.append((f"{label}, compile: true", comp, f"{len(calls)} / one graph"))
        fns = [lambda lrn=lrn, batch=batch: lrn.update(batch) for _, lrn, _ in arms]
        *updates, gemm = interleaved_rounds([*fns, replay_pass(calls)], repeats, LIMIT_ROUNDS)
        for (name, _, ops), update in zip(arms, updates, strict=True):
            paired = paired_ratio(update, gemm)
            rows.append(
                f"| {name} | {torch.get_num_threads()} | {min(update) * 1e3:.2f} | "
                f"{min(gemm) * 1e3:.2f} | {min(update) / min(gemm):.2f}x | {paired:.2f}x | "
                f"{ops} | {gflop:.3f} | {gflop / min(gemm):.0f} | "
                f"{'met' if paired <= 1.5 else 'missed'} |"
            )
            print(rows[-1], flush=True)
    return rows


def loop_update_s(B: int, repeats: int) -> float:
    loop = LoopMADDPG(N, D, A)
    b = random_batch(1, B, torch.Generator().manual_seed(0))
    return time_it(
        lambda: loop.update(b.obs[0], b.actions[0], b.rewards[0], b.next_obs[0], b.terminated[0]),
        repeats,
    )


def paper_scale_run(iterations: int, compile: bool = False) -> tuple[float, float, float]:
    from cptmarl.training.config import load_config
    from cptmarl.training.runner import Trainer

    config = load_config(
        {
            "env": "spread",
            "variant": "cpt",
            "agents": "tk92",
            "iterations": iterations,
            "seeds": [0],
            "compile": compile,
        }
    )
    trainer = Trainer(config)
    t0 = time.perf_counter()
    for _ in range(iterations):
        trainer.run_iteration()
    wall = time.perf_counter() - t0
    rows = trainer.rows
    env_rate = sum(r["env_steps_per_s"] for r in rows) / len(rows)
    upd_rate = sum(r["updates_per_s"] for r in rows[1:]) / max(1, len(rows) - 1)
    return wall, env_rate, upd_rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2, help="torch threads for updates")
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--iterations", type=int, default=200, help="paper-scale run length")
    parser.add_argument("--skip-run", action="store_true")
    parser.add_argument(
        "--out", type=Path, default=Path(__file__).resolve().parent / "results" / "learner.md"
    )
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    keep_freed_memory()  # as a training process does (cptmarl.training.allocator)

    lines = [
        "# Learner benchmark",
        "",
        f"Command: `python benchmarks/learner.py {' '.join(sys.argv[1:])}`".rstrip(),
        f"Machine: {cpu_model()}, "
        f"{torch.get_num_threads()} torch threads, torch {torch.__version__}, "
        f"Python {platform.python_version()}",
        "",
        "One update = critic step + actor step + Polyak update for all 3 agents "
        "(our Simple Spread sizes: 14 obs, 2 actions; MLP 128-128; random batches).",
        "",
        "| batch | loop, 1 seed (ms) | stacked, 1 seed (ms) | speed-up | stacked 5 seeds, "
        "per seed-update (ms) | ratio to 1 seed |",
        "|---|---|---|---|---|---|",
    ]
    verdicts = []
    for B in (128, 1024):
        loop = loop_update_s(B, args.repeats)
        one = stacked_update_s(1, B, "maddpg", args.repeats)
        five = stacked_update_s(5, B, "maddpg", args.repeats) / 5
        lines.append(
            f"| {B} | {loop * 1e3:.2f} | {one * 1e3:.2f} | {loop / one:.2f}x | "
            f"{five * 1e3:.2f} | {five / one:.2f} |"
        )
        print(lines[-1], flush=True)
        verdicts.append(
            f"batch {B}: stacked vs loop {loop / one:.2f}x (target >= 1.2x: "
            f"{'met' if loop / one >= 1.2 else 'missed'}); 5 stacked seeds cost "
            f"{five / one:.2f} of one seed per seed-update (target <= 0.8: "
            f"{'met' if five / one <= 0.8 else 'missed'})"
        )
    lines += ["", "Targets:", "", *[f"- {v}" for v in verdicts]]
    lines += [
        "",
        "## Distributional updates against a cpt update",
        "",
        "One seed, TK92 agents, the critic on its own observation and action; each side "
        "eager or each compiled (`compile: true`, what `compile: auto` gives runs of "
        f"enough updates). {RATIO_ROUNDS} interleaved rounds per arm: the best rounds' times "
        "and their ratio, and the median of the rounds' paired ratios (each round's "
        "distributional time over the cpt time of the same round), which moves least with "
        "the host's drift. Target: paired ratio <= 1.5x.",
        "",
        "| distributional | batch | torch threads | updates | cpt (ms) | distributional (ms) "
        "| best / best | paired | target |",
        "|---|---|---|---|---|---|---|---|---|",
        *ratio_rows((128, 1024), tuple(sorted({1, args.threads})), args.repeats),
    ]
    torch.set_num_threads(args.threads)
    lines += [
        "",
        "## Against the matmul limit (batch 128, 1 seed)",
        "",
        "The GEMMs of one update (forward and backward) are recorded from the update itself "
        "and replayed alone on random inputs of the same layout (`benchmarks/gemm_replay.py`); "
        f"the update and the replay take {LIMIT_ROUNDS} rounds in turn: the best rounds' "
        "times and their ratio, and the median of the rounds' paired ratios. Target: paired "
        "ratio <= 1.5x (update <= 1.5x its matmuls).",
        "",
        "| arm | torch threads | update (ms) | matmuls alone (ms) | best / best | paired | "
        "matmuls / aten ops per update | GFLOP per update | matmul GFLOP/s | target |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for threads in sorted({1, args.threads}):
        torch.set_num_threads(threads)
        lines += matmul_limit_rows(128, args.repeats)
    lines += [
        "",
        "## Levers (cpt update, batch 128, 1 seed, 1 and 2 torch threads)",
        "",
        "Each lever against the learner as shipped (fused Adam, eager), best of 3 interleaved "
        "rounds. torch.compile of the eager update breaks its graph at each backward and "
        "optimiser step, so the compiled pieces add guards and calls instead of removing them; "
        "`compile: true` traces the whole update as one graph instead (gradients by torch.func, "
        "Adam as tensor arithmetic on the optimisers' own state), whose kernels inductor's "
        "C++ wrapper (`cpp_wrapper`) calls. A first call includes its compile (less where "
        "inductor's cache already holds the graph).",
        "",
        "| lever | torch threads | update (ms) | / as shipped | first call (s) |",
        "|---|---|---|---|---|",
    ]
    for threads in (1, 2):
        torch.set_num_threads(threads)
        lines += lever_rows(128, args.repeats)
    torch.set_num_threads(args.threads)
    if not args.skip_run:
        torch.set_num_threads(1)
        for compile in (False, True):
            wall, env_rate, upd_rate = paper_scale_run(args.iterations, compile)
            lines += [
                "",
                f"Paper-scale Simple Spread run, CPT variant, one seed, {args.iterations} "
                "iterations x (10 envs x 100 steps + 100 updates at batch 128), 1 torch thread"
                f"{', compile: true (its compile included)' if compile else ''}: "
                f"**{wall:.1f} s** wall ({env_rate:.0f} env-steps/s in rollouts, "
                f"{upd_rate:.0f} updates/s after the first iteration). Target <= 120 s: "
                f"{'met' if wall <= 120 else 'missed'}.",
            ]
            print(lines[-1])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_results(args.out, lines, echo=False)
    print(f"written to {args.out}")


if __name__ == "__main__":
    main()
