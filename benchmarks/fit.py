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
4. Bruhin, Fehr-Duda & Epper (2010) (the authors' files, not shipped; skipped when the folder
   is absent): the single-type fit (``--errors per-subject``, llo weighting) of each data set
   next to the authors' own C=1 estimates, timed (target <= 5 s), and the 3-type mixture of
   the 246 men (9,874 CEs) from 10 restarts, timed (target <= 60 s).

``--parts bruhin`` runs part 4 alone and replaces its section in ``--out``.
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
TARGET_SINGLE_S = 5.0
TARGET_MIXTURE_S = 60.0
BRUHIN_HEADING = "## Bruhin, Fehr-Duda & Epper (2010)"
#: The authors' C=1 estimates (the first six numbers of their ``XXXX_startval_model1cl.csv``,
#: kept with the data in armoutihansen/EETML): alpha, beta, gamma+, gamma-, delta+, delta-.
AUTHORS_C1 = {
    "ch03": (1.04102, 1.07708, 0.48217, 0.48732, 0.86914, 1.02976),
    "ch06": (0.91632, 1.09339, 0.51887, 0.57859, 0.88595, 1.03863),
    "cn05": (0.44642, 1.11367, 0.31739, 0.38094, 1.29355, 0.95184),
}
C1_NAMES = ("alpha", "beta", "gamma", "delta", "elevation_gain", "elevation_loss")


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


def bruhin(lines: list[str], folder: Path) -> None:
    from cptmarl.fit.bruhin import FILES, read_bruhin2010
    from cptmarl.fit.likelihood_fit import fit_likelihood
    from cptmarl.fit.mixture import fit_mixture
    from cptmarl.fit.where import select_where

    spec = ModelSpec("ce", weighting="llo", utility_max=4.0)
    lines += [
        BRUHIN_HEADING,
        "",
        "`cptmarl fit --format bruhin2010 --weighting llo --errors per-subject`: CEs normal "
        "with sd sigma_{subject,domain} (z_max - z_min), sigmas profiled, 4 starts. The "
        "authors' C=1 estimates are the first six numbers of their supplement's "
        "`XXXX_startval_model1cl.csv`. Times are of fits after a first one in the same process "
        "(the first pays one-time setup, measured below).",
        "",
        "| data | CEs | subjects | alpha | beta | gamma+ | gamma- | delta+ | delta- | "
        "log-likelihood | fit (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    t0 = time.perf_counter()
    fit_likelihood(read_bruhin2010(folder / "ch06_data.csv"), spec, starts=1)
    first = time.perf_counter() - t0
    for name in FILES:
        data = read_bruhin2010(folder / name)
        t0 = time.perf_counter()
        r = fit_likelihood(data, spec, starts=4)
        wall = time.perf_counter() - t0
        stem = name.removesuffix("_data.csv")
        ours = " | ".join(f"{r.estimates[n]:.4f}" for n in C1_NAMES)
        theirs = " | ".join(f"{v:.4f}" for v in AUTHORS_C1[stem])
        n_subj = r.metrics["n_subjects"]
        lines.append(
            f"| {FILES[name]} (cptmarl) | {len(data)} | {n_subj} | {ours} | "
            f"{r.metrics['log_likelihood']:.2f} | {wall:.2f} |"
        )
        lines.append(f"| {FILES[name]} (authors) | | | {theirs} | | |")
    lines += [
        "",
        f"First call in a fresh process (Zurich 2006, 1 start): {first:.2f} s. Target for a "
        f"single-type fit: <= {TARGET_SINGLE_S:g} s.",
        "",
    ]
    men = select_where(read_bruhin2010(folder), "female==0")
    t0 = time.perf_counter()
    mix = fit_mixture(men, spec, 3, restarts=10, seed=0)
    wall = time.perf_counter() - t0
    lines += [
        f"3-type mixture, men of the three experiments pooled ({len(men)} CEs, "
        f"{mix.metrics['n_subjects']} subjects), 10 restarts by EM: **{wall:.1f} s** "
        f"(target <= {TARGET_MIXTURE_S:g} s; {mix.metrics['em_iterations']} EM iterations), "
        f"{mix.restarts_at_best} of 10 restarts at the best log-likelihood "
        f"{mix.log_likelihood:.2f}; restarts: "
        + ", ".join(f"{v:.2f}" for v in sorted(mix.restart_log_likelihoods, reverse=True))
        + ".",
        "",
        "| type | share | " + " | ".join(C1_NAMES) + " |",
        "|---|---|" + "---|" * len(C1_NAMES),
    ]
    for t, params in enumerate(mix.types):
        lines.append(
            f"| {t + 1} | {float(mix.shares[t]):.3f} | "
            + " | ".join(f"{params[n]:.3f}" for n in C1_NAMES)
            + " |"
        )
    lines.append("")
    print("\n".join(lines[-12:]), flush=True)


def _replace_section(text: str, heading: str, section: list[str]) -> str:
    """``text`` with the section under ``heading`` (up to the next ``## `` heading or the
    closing "Whole benchmark" line) replaced by ``section`` (appended when absent)."""
    lines = text.split("\n")
    if heading not in lines:
        return text.rstrip("\n") + "\n\n" + "\n".join(section) + "\n"
    start = lines.index(heading)
    end = start + 1
    while end < len(lines) and not (
        lines[end].startswith("## ") or lines[end].startswith("Whole benchmark")
    ):
        end += 1
    return "\n".join(lines[:start] + section + lines[end:])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared/data/choices13k")
    parser.add_argument("--splits", type=int, default=5)
    parser.add_argument("--draws", type=int, default=20)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/fit.md")
    parser.add_argument("--bruhin", type=Path, default=ROOT.parent / "shared/data/bruhin2010")
    parser.add_argument("--parts", choices=("all", "bruhin"), default="all")
    args = parser.parse_args()
    if args.parts == "bruhin":
        section: list[str] = []
        bruhin(section, args.bruhin)
        old = args.out.read_text() if args.out.is_file() else "# cptmarl fit: checks and timings\n"
        machine = (
            f"`python benchmarks/fit.py {' '.join(sys.argv[1:])}` on {cpu_model()}, "
            f"{os.cpu_count()} cores, torch {torch.__version__}, torch threads "
            f"{torch.get_num_threads()}, load average {os.getloadavg()[0]:.2f} at the end."
        )
        args.out.write_text(_replace_section(old, BRUHIN_HEADING, [*section, machine, ""]))
        print(f"written {args.out}")
        return 0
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
    if (args.bruhin / "ch03_data.csv").is_file():
        bruhin(lines, args.bruhin)
    else:
        lines += [f"Bruhin et al. (2010): skipped ({args.bruhin} not found).", ""]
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
