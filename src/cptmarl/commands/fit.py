"""``cptmarl fit``: CPT fitted to certainty equivalents or choices; ``cptmarl fit recover``.

Examples::

    cptmarl fit --kind ce --data tk92-table3 --out runs/fit-tk92
    cptmarl fit --kind choice --data ../shared/data/choices13k --format choices13k \\
        --test-fraction 0.1 --seed 0 --out runs/fit-c13k
    cptmarl fit --data my_ces.csv --fix lam=2.25 --weighting prelec --out runs/mine
    cptmarl fit recover --data tk92-table3 --draws 50 --out runs/recover-tk92
    cptmarl fit --format bruhin2010 --data ../shared/data/bruhin2010 --where female==0 \\
        --weighting llo --errors per-subject --mixture 3 --restarts 10 --out runs/fit-mix

Everything is computed before anything is written; the files of ``--out`` then appear
together (a new folder is renamed into place; in an existing one each file is replaced
atomically). See docs/fit.md.
"""

from __future__ import annotations

import argparse
import math
from fractions import Fraction

from cptmarl.commands.arguments import directory_path, whole_number
from cptmarl.errors import UserError

KINDS = ("ce", "choice")
FORMATS = ("csv", "choices13k", "bruhin2010")
MODELS = ("cpt", "eu", "ev")
WEIGHTINGS = ("tk", "prelec", "pwl", "identity", "llo", "prelec2")
ERRORS = ("none", "per-subject")
LOSSES = ("sse", "binomial", "mse")


def _fraction(text: str) -> float:
    """A number in [0, 1): ``0.1``, ``1e-1``, ``1/10``."""
    try:
        value = float(Fraction(text.strip()))
    except (ValueError, ZeroDivisionError, OverflowError):
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0.0 <= value < 1.0:
        raise argparse.ArgumentTypeError(f"{text!r} must lie in [0, 1)")
    return value


def _assignment_words(text: str) -> list[str]:
    """``lam=2.25`` or ``lam=2.25,gamma=0.61`` -> the single assignments."""
    words = [w.strip() for w in text.split(",") if w.strip()]
    if not words:
        raise argparse.ArgumentTypeError("empty; write NAME=VALUE, e.g. lam=2.25")
    return words


def parse_assignments(words: list[str], flag: str) -> dict[str, float]:
    """``["lam=2.25", "gamma=0.61"]`` -> ``{"lam": 2.25, "gamma": 0.61}`` (numbers as people
    write them: ``3e-4``, ``1/3``); UserError naming the flag for anything else."""
    out: dict[str, float] = {}
    for group in words:
        for word in _assignment_words(group):
            name, sep, value = word.partition("=")
            name = name.strip()
            if not sep or not name or not value.strip():
                raise UserError(f"{flag} {word!r}: write NAME=VALUE, e.g. {flag} lam=2.25")
            try:
                number = float(Fraction(value.strip()))
            except (ValueError, ZeroDivisionError, OverflowError):
                try:
                    number = float(value)
                except ValueError:
                    raise UserError(f"{flag} {word!r}: {value!r} is not a number") from None
            if not math.isfinite(number):
                raise UserError(f"{flag} {word!r}: the value must be a finite number")
            if name in out:
                raise UserError(f"{flag} names {name} twice")
            out[name] = number
    return out


def _common(parser: argparse.ArgumentParser, *, required: bool) -> None:
    """The data and model options of ``fit`` and ``fit recover``."""
    parser.add_argument(
        "--data",
        required=required,
        metavar="DATA",
        help="tk92-table3 (built in), a CSV file, a Choices13k folder, or Bruhin et al.'s "
        "files (one, or their folder: pooled)",
    )
    parser.add_argument(
        "--kind", choices=KINDS, default=None, help="ce or choice (default: from the data)"
    )
    parser.add_argument(
        "--format",
        dest="fmt",
        choices=FORMATS,
        default=None,
        help="csv, choices13k (a folder with c13k_selections.csv and c13k_problems.json; the "
        "default for such a folder, else csv) or bruhin2010 (Bruhin et al. 2010's CSVs)",
    )
    parser.add_argument(
        "--all-problems",
        action="store_true",
        help="Choices13k: every row, not only the 9,831 with Feedback and no ambiguity",
    )
    parser.add_argument(
        "--model",
        choices=MODELS,
        default="cpt",
        help="cpt (default), eu (expected power utility) or ev (expected value)",
    )
    parser.add_argument(
        "--weighting",
        choices=WEIGHTINGS,
        default="tk",
        help="cpt's weighting (default tk; llo and prelec2 have an elevation per domain)",
    )
    parser.add_argument(
        "--where",
        metavar="COLUMN==VALUE",
        default=None,
        help="keep the rows whose column has this value, e.g. --where female==0",
    )
    parser.add_argument(
        "--pwl-segments",
        type=whole_number,
        default=4,
        metavar="N",
        help="pieces of the pwl weighting (knots at k/N; default 4)",
    )
    parser.add_argument(
        "--loss",
        choices=LOSSES,
        default=None,
        help="sse (CEs, the default), binomial (choices, the default) or mse (choices)",
    )
    parser.add_argument(
        "--fix",
        nargs="+",
        action="extend",
        default=[],
        metavar="NAME=VALUE",
        help="hold parameters at values, e.g. --fix lam=2.25 gamma=0.61 (ref=X moves the "
        "reference point)",
    )
    parser.add_argument(
        "--starts", type=whole_number, default=4, help="optimiser starts (default 4)"
    )
    parser.add_argument("--seed", type=whole_number, default=0, help="split/bootstrap seed")
    parser.add_argument(
        "--threads",
        type=whole_number,
        default=1,
        help="torch threads (default 1: the fit's tensors are small, and on a busy 2-core "
        "machine 2 threads made the Choices13k fit 17-30x slower, docs/fit.md)",
    )
    parser.add_argument("--out", required=required, type=directory_path, help="output folder")
    parser.add_argument("--quiet", action="store_true", help="print only the final line")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``fit`` (and ``fit recover``) to the CLI."""
    p = subparsers.add_parser(
        "fit",
        help="fit CPT to certainty equivalents or choices (see docs/fit.md)",
        usage="%(prog)s --data DATA --out DIR [options]\n       %(prog)s recover --data DATA "
        "--out DIR [options]",
        description=(
            "Fit CPT to people's certainty equivalents (--kind ce; least squares on the CE) "
            "or choices between two lotteries (--kind choice; logit P(B) = "
            "sigmoid(phi (V(B) - V(A))), binomial likelihood). Writes params.json (an agent "
            "profile: agents: [{fit: DIR/params.json}]), fit.csv, metrics.json, "
            "identifiability.json, report.md and fit.png into --out. `cptmarl fit recover "
            "--help`: parameter recovery on a data set's design."
        ),
    )
    _common(p, required=False)
    p.add_argument(
        "--test-fraction",
        type=_fraction,
        default=0.0,
        metavar="F",
        help="hold out this share of the problems (whole problems), drawn with --seed",
    )
    p.add_argument(
        "--bootstrap",
        type=whole_number,
        default=100,
        metavar="B",
        help="bootstrap resamples for 95%% CIs (default 100; 0: none)",
    )
    p.add_argument(
        "--errors",
        choices=ERRORS,
        default="none",
        help="none (the --loss) or per-subject: CEs normal with sd sigma_{subject,domain} * "
        "(z_max - z_min), maximum likelihood (Bruhin et al. 2010; CIs by a bootstrap over "
        "subjects)",
    )
    p.add_argument(
        "--per-subject",
        action="store_true",
        help="with --errors per-subject: also one parameter set per subject (subjects.csv)",
    )
    p.add_argument(
        "--mixture",
        type=whole_number,
        default=None,
        metavar="C",
        help="with --errors per-subject: a mixture of C types by EM (types.csv, mixture.json)",
    )
    p.add_argument(
        "--restarts", type=whole_number, default=10, help="--mixture's random restarts (10)"
    )
    p.set_defaults(handler=run_fit, fit_parser=p)
    sub = p.add_subparsers(dest="fit_command", metavar="SUBCOMMAND")
    r = sub.add_parser(
        "recover",
        prog=f"{p.prog} recover",  # not from fit's two-line usage
        usage="%(prog)s --data DATA --out DIR [options]",
        help="simulate data from known parameters on a design, refit, report the errors",
        description=(
            "Parameter recovery: draw true parameters from the usual ranges (alpha, beta in "
            "[0.5, 1], lambda in [1, 3], gamma, delta in [0.4, 0.9], phi 0.5-2x the fitted "
            "phi), simulate data on the design of --data (binomial choices with each row's "
            "number of choices; CEs plus Gaussian noise), refit each, and write recovery.md, "
            "recovery.json, recovery.csv and recovery.png into --out."
        ),
    )
    _common(r, required=True)
    r.add_argument("--draws", type=whole_number, default=20, help="simulated data sets")
    r.add_argument(
        "--true",
        nargs="+",
        action="extend",
        default=[],
        metavar="NAME=VALUE",
        help="pin true values instead of drawing them, e.g. --true alpha=0.88",
    )
    r.add_argument(
        "--noise-sd",
        type=float,
        default=None,
        help="CE data: noise sd in money units (default: the real fit's residual RMSE)",
    )
    r.set_defaults(handler=run_recover)


# ----------------------------------------------------------------------------- run
def _options(args: argparse.Namespace):
    from cptmarl.fit.run import FitOptions

    return FitOptions(
        data=args.data,
        out=args.out,
        kind=args.kind,
        fmt=args.fmt,
        all_problems=args.all_problems,
        model=args.model,
        weighting=args.weighting,
        pwl_segments=args.pwl_segments,
        loss=args.loss,
        fixed=parse_assignments(args.fix, "--fix"),
        starts=args.starts,
        seed=args.seed,
        threads=args.threads,
        test_fraction=getattr(args, "test_fraction", 0.0),
        bootstrap=getattr(args, "bootstrap", 0),
        errors=getattr(args, "errors", "none"),
        per_subject=getattr(args, "per_subject", False),
        mixture=getattr(args, "mixture", None),
        restarts=getattr(args, "restarts", 10),
        where=args.where,
        draws=getattr(args, "draws", None),
    )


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

    truth = parse_assignments(args.true, "--true")
    lines = recover_and_write(_options(args), truth, args.noise_sd, progress=_say(args))
    _print(lines, args.quiet)
    return 0
