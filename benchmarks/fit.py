"""Benchmark and checks of ``cptmarl fit``: TK92 Table 3, Choices13k held-out MSE, fit time,
parameter recovery on the Choices13k design.

    python benchmarks/fit.py [--data ../shared/data/choices13k] [--splits 5] [--draws 20]
                             [--out benchmarks/results/fit.md]

Parts (each with its wall time):

1. Table 3 (built in): CPT with TK forms, least squares on the 56 CEs, 200 bootstrap resamples;
   the fitted alpha, beta, gamma, delta and RMSE next to TK92's medians.
2. Choices13k (9,831 problems with feedback and no ambiguity; not shipped, skipped when the
   folder is absent): 90/10 splits by problem, seeds 0..splits-1; held-out MSE of P(B) against
   ``bRate`` for EV, EU (power utility) and CPT (TK forms), all with the logit choice rule and
   the binomial likelihood (and CPT with the MSE loss); the CPT fit's time (4 starts) at 1 and
   at 2 torch threads.
3. Recovery on the Choices13k design: ``draws`` parameter sets from the usual ranges, binomial
   choices with each problem's number of choices, refitted from 2 starts.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import torch
from harness import cpu_model, write_results

from cptmarl.fit import ModelSpec, fit, load_data, recover, tk92_table3
from cptmarl.fit.tk92 import PUBLISHED

ROOT = Path(__file__).resolve().parents[1]
TARGET_MSE = 0.0200
TARGET_SECONDS = 30.0


def table3(lines: list[str]) -> None:
    t0 = time.perf_counter()
    result = fit(tk92_table3(), ModelSpec("ce"), starts=4, bootstrap=200)
    wall = time.perf_counter() - t0
    lines += [
        "## Tversky & Kahneman (1992), Table 3",
        "",
        "CPT (TK forms) fitted by least squares to the 56 median CEs, gains and losses "
        f"together; 4 starts ({result.metrics['starts_at_best']} at the best loss), 200 bootstrap "
        f"resamples of rows for the CIs; {wall:.2f} s in all (fit {result.metrics['wall_s']:.2f} "
        "s).",
        "",
        "| parameter | fitted | 95% CI | TK92 (medians of per-subject fits) |",
        "|---|---|---|---|",
    ]
    for name in ("alpha", "beta", "gamma", "delta"):
        lo, hi = result.ci95[name]
        lines.append(
            f"| {name} | {result.estimates[name]:.3f} | [{lo:.3f}, {hi:.3f}] | {PUBLISHED[name]} |"
        )
    lines += [
        f"| lambda | not identified (held at {result.estimates['lam']}) | - | 2.25 (from other, "
        "mixed prospects) |",
        "",
        f"RMSE {result.metrics['train_rmse']:.3f} (money units). Lambda: "
        + result.identifiability.not_identified["lam"]
        + ".",
        "",
    ]
    t0 = time.perf_counter()
    rec = recover(tk92_table3(), ModelSpec("ce"), draws=50, seed=0, starts=2)
    lines += [
        f"Recovery on Table 3's design (50 draws, {time.perf_counter() - t0:.1f} s): CEs "
        f"simulated with Gaussian noise of the fit's RMSE; lambda is not recovered (not "
        "identified).",
        "",
        "| parameter | true range | bias | MAE | RMSE | corr(true, fitted) |",
        "|---|---|---|---|---|---|",
    ]
    lines += _recovery_rows(rec)
    lines.append("")
    print("\n".join(lines[-24:]), flush=True)


def _recovery_rows(rec) -> list[str]:
    out = []
    for name in rec.names:
        e = rec.errors[name]
        out.append(
            f"| {name} | [{e['range'][0]:.3f}, {e['range'][1]:.3f}] | {e['bias']:+.4f} | "
            f"{e['mae']:.4f} | {e['rmse']:.4f} | {e['corr']:.4f} |"
        )
    return out


def choices13k(lines: list[str], folder: Path, splits: int, draws: int) -> None:
    t0 = time.perf_counter()
    data = load_data(folder, kind="choice", fmt="choices13k")
    load_s = time.perf_counter() - t0
    lines += [
        "## Choices13k (Peterson et al. 2021)",
        "",
        f"{len(data)} problems (Feedback and no ambiguity; read in {load_s:.1f} s). 90/10 "
        "split by problem, seed S; held-out MSE of the predicted P(B) against `bRate`; logit "
        "choice rule P(B) = sigmoid(phi (V(B) - V(A))), binomial likelihood with 5 choices "
        f"per subject. Target for CPT: <= {TARGET_MSE:.4f}.",
        "",
        "| seed | EV | EU (power) | CPT (TK forms) | CPT, MSE loss | CPT fit (s) | CPT alpha, "
        "beta, lambda, gamma, delta, phi |",
        "|---|---|---|---|---|---|---|",
    ]
    cpt_mse, ev_mse = [], []
    for seed in range(splits):
        row = {}
        for model in ("ev", "eu", "cpt"):
            r = fit(data, ModelSpec("choice", model=model), test_fraction=0.1, seed=seed)
            row[model] = r
        mse_loss = fit(data, ModelSpec("choice"), test_fraction=0.1, seed=seed, loss="mse")
        cpt = row["cpt"]
        cpt_mse.append(cpt.metrics["test_mse"])
        ev_mse.append(row["ev"].metrics["test_mse"])
        e = cpt.estimates
        params = ", ".join(f"{e[k]:.3f}" for k in ("alpha", "beta", "lam", "gamma", "delta"))
        lines.append(
            f"| {seed} | {row['ev'].metrics['test_mse']:.4f} | "
            f"{row['eu'].metrics['test_mse']:.4f} | {cpt.metrics['test_mse']:.4f} | "
            f"{mse_loss.metrics['test_mse']:.4f} | {cpt.metrics['wall_s']:.1f} | "
            f"{params}, {cpt.phi:.3f} |"
        )
        print(lines[-1], flush=True)
    mean = sum(cpt_mse) / len(cpt_mse)
    met = sum(m <= TARGET_MSE for m in cpt_mse)
    ratio = sum(c / v for c, v in zip(cpt_mse, ev_mse, strict=True)) / len(cpt_mse)
    lines += [
        "",
        f"CPT (binomial likelihood, the default) held-out MSE over the {splits} splits: mean "
        f"{mean:.4f}, best {min(cpt_mse):.4f}, worst {max(cpt_mse):.4f}; <= {TARGET_MSE:.4f} on "
        f"{met} of {splits} (seed 0: {cpt_mse[0]:.4f}). Against EV on the same split CPT's MSE "
        f"is {ratio:.2f}x on average: the splits differ in how hard their held-out problems "
        "are.",
        "",
    ]
    lines += ["### Fit time (seed 0, CPT, 4 starts, no bootstrap)", ""]
    lines += [
        "| torch threads | fit wall (s) | steps | load average |",
        "|---|---|---|---|",
    ]
    before = torch.get_num_threads()
    for threads in (1, 2):
        torch.set_num_threads(threads)
        r = fit(data, ModelSpec("choice"), test_fraction=0.1, seed=0)
        lines.append(
            f"| {threads} | {r.metrics['wall_s']:.2f} | {r.metrics['iterations']} | "
            f"{os.getloadavg()[0]:.1f} |"
        )
        print(lines[-1], flush=True)
    torch.set_num_threads(before)
    t0 = time.perf_counter()
    boot = fit(data, ModelSpec("choice"), test_fraction=0.1, seed=0, bootstrap=20)
    lines += [
        "",
        f"Target: <= {TARGET_SECONDS:g} s on 2 cores. With 20 bootstrap resamples the same fit "
        f"takes {time.perf_counter() - t0:.1f} s ({boot.metrics['bootstrap_wall_s']:.1f} s of "
        "them the resamples, each refitted from the fit's optimum); the CLI's default of 100 "
        "resamples takes about five times that.",
        "",
    ]
    t0 = time.perf_counter()
    rec = recover(data, ModelSpec("choice"), draws=draws, seed=0, starts=2)
    lines += [
        f"### Recovery on the Choices13k design ({draws} draws, {time.perf_counter() - t0:.0f} s)",
        "",
        "True parameters uniform in alpha, beta in [0.5, 1], lambda in [1, 3], gamma, delta in "
        f"[0.4, 0.9], phi 0.5-2x the fitted phi ({rec.reference.phi:.3f}); choices drawn "
        "binomially with each problem's number of choices (5 per subject); each set refitted "
        "from 2 starts that do not know the truth.",
        "",
        "| parameter | true range | bias | MAE | RMSE | corr(true, fitted) |",
        "|---|---|---|---|---|---|",
    ]
    lines += _recovery_rows(rec)
    lines.append("")
    print("\n".join(lines[-10:]), flush=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared/data/choices13k")
    parser.add_argument("--splits", type=int, default=5)
    parser.add_argument("--draws", type=int, default=20)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/fit.md")
    args = parser.parse_args()
    t0 = time.perf_counter()
    lines = [
        "# cptmarl fit: checks and timings",
        "",
        f"`{' '.join(['python', 'benchmarks/fit.py', *sys.argv[1:]])}`. {cpu_model()}, "
        f"{os.cpu_count()} cores, torch {torch.__version__}, Python {platform.python_version()}"
        f", torch threads: {torch.get_num_threads()} unless a table says otherwise; "
        f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}. Load average at the "
        f"start: {os.getloadavg()[0]:.2f} (the machine is shared; times are wall clock).",
        "",
    ]
    table3(lines)
    if (args.data / "c13k_problems.json").is_file():
        choices13k(lines, args.data, args.splits, args.draws)
    else:
        lines += [f"Choices13k: skipped ({args.data} not found).", ""]
    lines += [
        f"Whole benchmark: {time.perf_counter() - t0:.0f} s; load average at the end "
        f"{os.getloadavg()[0]:.2f}.",
        "",
    ]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_results(args.out, lines, echo=False)
    print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
