"""``cptmarl fit``: CPT fitted to certainty equivalents or choices; ``cptmarl fit recover``.

Examples::

    cptmarl fit --kind ce --data tk92-table3 --out runs/fit-tk92
    cptmarl fit --kind choice --data ../shared/data/choices13k --format choices13k \\
        --test-fraction 0.1 --seed 0 --out runs/fit-c13k
    cptmarl fit --data my_ces.csv --fix lam=2.25 --weighting prelec --out runs/mine
    cptmarl fit recover --data tk92-table3 --draws 50 --out runs/recover-tk92
    cptmarl fit --format bruhin2010 --data ../shared/data/bruhin2010 --where female==0 \\
        --weighting llo --errors per-subject --mixture 3 --restarts 10 --out runs/fit-mix

This module parses the options and prints; [`cptmarl.fit.run`][cptmarl.fit.run] fits and
writes the files (all computed first, then written together). See docs/fit.md.
"""

from __future__ import annotations

import argparse
from fractions import Fraction

from cptmarl.commands.arguments import directory_path, whole_number

KINDS = ("ce", "choice")
FORMATS = ("csv", "choices13k", "bruhin2010")
MODELS = ("cpt", "eu", "ev")
WEIGHTINGS = ("tk", "prelec", "pwl", "identity", "llo", "prelec2")
ERRORS = ("none", "per-subject")
LOSSES = ("sse", "binomial", "mse")
HELP = {
    "data": "tk92-table3 (built in), a CSV file, a Choices13k folder, or Bruhin et al.'s "
    "files (one, or their folder: pooled)",
    "kind": "ce or choice (default: from the data)",
    "format": "csv, choices13k (a folder with c13k_selections.csv and c13k_problems.json; the "
    "default for such a folder, else csv) or bruhin2010 (Bruhin et al. 2010's CSVs)",
    "all-problems": "Choices13k: every row, not only the 9,831 with Feedback and no ambiguity",
    "model": "cpt (default), eu (expected power utility) or ev (expected value)",
    "weighting": "cpt's weighting (default tk; llo and prelec2 have an elevation per domain)",
    "where": "keep the rows whose column has this value, e.g. --where female==0",
    "pwl-segments": "pieces of the pwl weighting (knots at k/N; default 4)",
    "loss": "sse (CEs, the default), binomial (choices, the default) or mse (choices)",
    "fix": "hold parameters at values, e.g. --fix lam=2.25 gamma=0.61 (ref=X moves the "
    "reference point)",
    "threads": "torch threads (default 1: the fit's tensors are small, and on a busy 2-core "
    "machine 2 threads made the Choices13k fit 17-30x slower, docs/fit.md)",
    "test-fraction": "hold out this share of the problems (whole problems), drawn with --seed",
    "bootstrap": "bootstrap resamples for 95%% CIs (default 100; 0: none)",
    "errors": "none (the --loss) or per-subject: CEs normal with sd sigma_{subject,domain} * "
    "(z_max - z_min), maximum likelihood (Bruhin et al. 2010; CIs: bootstrap over subjects)",
    "per-subject": "with --errors per-subject: also one parameter set per subject (subjects.csv)",
    "mixture": "with --errors per-subject: a mixture of C types by EM (types.csv, mixture.json)",
    "fit": "Fit CPT to people's certainty equivalents (--kind ce; least squares on the CE, or "
    "--errors per-subject) or choices between two lotteries (--kind choice; logit P(B) = "
    "sigmoid(phi (V(B) - V(A))), binomial likelihood). Writes params.json (an agent profile: "
    "agents: [{fit: DIR/params.json}]), fit.csv, metrics.json, identifiability.json, report.md "
    "and fit.png into --out. `cptmarl fit recover --help`: parameter recovery on a design.",
    "recover": "Parameter recovery: draw true parameters from the usual ranges (alpha, beta in "
    "[0.5, 1], lambda in [1, 3], gamma, delta in [0.4, 0.9], phi 0.5-2x the fitted phi), "
    "simulate data on the design of --data (binomial choices with each row's number of "
    "choices; CEs plus Gaussian noise), refit each, and write recovery.md, recovery.json, "
    "recovery.csv and recovery.png into --out.",
    "noise-sd": "CE data: noise sd in money units (default: the real fit's residual RMSE)",
}


def _fraction(text: str) -> float:
    """A number in [0, 1): ``0.1``, ``1e-1``, ``1/10``."""
    try:
        value = float(Fraction(text.strip()))
    except (ValueError, ZeroDivisionError, OverflowError):
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0.0 <= value < 1.0:
        raise argparse.ArgumentTypeError(f"{text!r} must lie in [0, 1)")
    return value


def _common(p: argparse.ArgumentParser, *, required: bool) -> None:
    """The data and model options of ``fit`` and ``fit recover``."""
    words = dict(nargs="+", action="extend", default=[], metavar="NAME=VALUE")
    p.add_argument("--data", required=required, metavar="DATA", help=HELP["data"])
    p.add_argument("--kind", choices=KINDS, default=None, help=HELP["kind"])
    p.add_argument("--format", dest="fmt", choices=FORMATS, default=None, help=HELP["format"])
    p.add_argument("--all-problems", action="store_true", help=HELP["all-problems"])
    p.add_argument("--model", choices=MODELS, default="cpt", help=HELP["model"])
    p.add_argument("--weighting", choices=WEIGHTINGS, default="tk", help=HELP["weighting"])
    p.add_argument("--where", metavar="COLUMN==VALUE", default=None, help=HELP["where"])
    p.add_argument(
        "--pwl-segments", type=whole_number, default=4, metavar="N", help=HELP["pwl-segments"]
    )
    p.add_argument("--loss", choices=LOSSES, default=None, help=HELP["loss"])
    p.add_argument("--fix", dest="fixed", **words, help=HELP["fix"])
    p.add_argument("--starts", type=whole_number, default=4, help="optimiser starts (default 4)")
    p.add_argument("--seed", type=whole_number, default=0, help="split/bootstrap seed")
    p.add_argument("--threads", type=whole_number, default=1, help=HELP["threads"])
    p.add_argument("--out", required=required, type=directory_path, help="output folder")
    p.add_argument("--quiet", action="store_true", help="print only the final line")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``fit`` (and ``fit recover``) to the CLI."""
    usage = "%(prog)s --data DATA --out DIR [options]"
    p = subparsers.add_parser(
        "fit",
        help="fit CPT to certainty equivalents or choices (see docs/fit.md)",
        usage=f"{usage}\n       %(prog)s recover --data DATA --out DIR [options]",
        description=HELP["fit"],
    )
    _common(p, required=False)
    frac, count = dict(type=_fraction, metavar="F"), dict(type=whole_number, metavar="B")
    p.add_argument("--test-fraction", default=0.0, **frac, help=HELP["test-fraction"])
    p.add_argument("--bootstrap", default=100, **count, help=HELP["bootstrap"])
    p.add_argument("--errors", choices=ERRORS, default="none", help=HELP["errors"])
    p.add_argument("--per-subject", action="store_true", help=HELP["per-subject"])
    p.add_argument("--mixture", type=whole_number, metavar="C", help=HELP["mixture"])
    p.add_argument("--restarts", type=whole_number, default=10, help="--mixture's restarts (10)")
    p.set_defaults(handler=run_fit, fit_parser=p)
    sub = p.add_subparsers(dest="fit_command", metavar="SUBCOMMAND")
    help_ = "simulate data from known parameters on a design, refit, report the errors"
    # prog: not from fit's two-line usage
    r = sub.add_parser("recover", prog=f"{p.prog} recover", usage=usage, help=help_)
    r.description = HELP["recover"]
    _common(r, required=True)
    r.add_argument("--draws", type=whole_number, default=20, help="simulated data sets")
    pin = "pin true values instead of drawing them, e.g. --true alpha=0.88"
    r.add_argument("--true", nargs="+", action="extend", default=[], metavar="NAME=VALUE", help=pin)
    r.add_argument("--noise-sd", type=float, default=None, help=HELP["noise-sd"])
    r.set_defaults(handler=run_recover)


def _options(args: argparse.Namespace):
    """The parsed options as [`FitOptions`][cptmarl.fit.run.FitOptions]."""
    from dataclasses import fields

    from cptmarl.fit.run import FitOptions

    names = [f.name for f in fields(FitOptions) if hasattr(args, f.name)]
    return FitOptions(**{name: getattr(args, name) for name in names})


def _print(lines: list[str], quiet: bool) -> None:
    if not quiet:
        print("\n".join(lines[:-1]))
    print(lines[-1])


def _say(args):
    return None if args.quiet else (lambda msg: print(msg, flush=True))


def run_fit(args: argparse.Namespace) -> int:
    if args.data is None or args.out is None:
        missing = "--data" if args.data is None else "--out"
        args.fit_parser.error(f"the following arguments are required: {missing}")
    from cptmarl.fit.run import run_fit as fit_and_write

    _print(fit_and_write(_options(args), progress=_say(args)), args.quiet)
    return 0


def run_recover(args: argparse.Namespace) -> int:
    from cptmarl.fit.run import run_recover as recover_and_write

    lines = recover_and_write(_options(args), args.true, args.noise_sd, progress=_say(args))
    _print(lines, args.quiet)
    return 0
