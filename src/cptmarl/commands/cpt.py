"""``cptmarl cpt value``: the CPT value, decision weights and certainty equivalent of a lottery.

Example::

    cptmarl cpt value --outcomes 100 -100 --probs 0.5 0.5 --preset tk92
    cptmarl cpt value --outcomes 100 -100 --probs 0.5 0.5 --alpha 0.9 --lam 1.5 --json
    cptmarl cpt value --outcomes 30 0 --probs 0.5 0.5 --ref 10

The parameters start from ``--preset`` (default ``tk92``); each of ``--alpha --beta --lam
--gamma --delta --ref --weighting`` given overrides that field.
"""

from __future__ import annotations

import argparse
import json
from fractions import Fraction

from cptmarl.errors import UserError

_FIELDS = ("alpha", "beta", "lam", "gamma", "delta", "ref")


def _number(text: str) -> float:
    """A float, or a fraction such as ``1/3`` (so that ``1/3 1/3 1/3`` sums to 1)."""
    try:
        value = float(Fraction(text.strip()))
    except (ValueError, ZeroDivisionError):
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    except OverflowError:  # e.g. 1e400: Fraction is exact, the float is not
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}") from None
    return value


def _finite(text: str) -> float:
    """A finite float (``nan``, ``inf`` and ``1e999`` are refused by argparse, in one line)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return value


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``cpt`` (with its ``value`` subcommand) to the CLI."""
    cpt = subparsers.add_parser(
        "cpt",
        help="CPT math: value, decision weights, certainty equivalent",
        description="Cumulative Prospect Theory calculations (see docs/cpt.md).",
    )
    sub = cpt.add_subparsers(dest="cpt_command", metavar="SUBCOMMAND")
    cpt.set_defaults(handler=lambda args: _help(cpt))

    value = sub.add_parser(
        "value",
        help="CPT value of a discrete lottery",
        description=(
            "Exact CPT value, rank-dependent decision weights and certainty equivalent of a "
            "discrete lottery. Parameters start from --preset (default tk92); any of "
            "--alpha/--beta/--lam/--gamma/--delta/--ref/--weighting overrides a field."
        ),
    )
    value.add_argument("--outcomes", type=_number, nargs="+", required=True, metavar="X")
    value.add_argument(
        "--probs", type=_number, nargs="+", required=True, metavar="P", help="e.g. 0.5 or 1/3"
    )
    value.add_argument("--preset", default=None, help="named parameter set (tk92, neutral)")
    value.add_argument("--alpha", type=_finite, help="curvature of gains, u(x)=x^alpha")
    value.add_argument("--beta", type=_finite, help="curvature of losses, u(x)=-lam(-x)^beta")
    value.add_argument("--lam", type=_finite, help="loss aversion lambda")
    value.add_argument("--gamma", type=_finite, help="weighting parameter of gains (w+)")
    value.add_argument("--delta", type=_finite, help="weighting parameter of losses (w-)")
    value.add_argument(
        "--ref",
        type=_number,
        help="reference point (default 0): outcomes >= ref are gains, valued u(x - ref)",
    )
    value.add_argument("--weighting", choices=("tk", "prelec", "identity", "pwl"))
    value.add_argument(
        "--pwl-gain", type=_finite, nargs="+", metavar="L", help="pwl list of w+ (s1 i1 ... bp1 ..)"
    )
    value.add_argument("--pwl-loss", type=_finite, nargs="+", metavar="L", help="pwl list of w-")
    value.add_argument("--json", action="store_true", help="print one JSON object")
    value.set_defaults(handler=_value)


def _help(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 0


def _params(args: argparse.Namespace):
    from cptmarl.cpt import get_preset

    base = get_preset(args.preset if args.preset is not None else "tk92")
    changes = {f: getattr(args, f) for f in _FIELDS if getattr(args, f) is not None}
    if args.weighting is not None:
        changes["weighting"] = args.weighting
    kind = changes.get("weighting", base.weighting)
    if kind == "pwl":
        changes["pwl_gain"] = args.pwl_gain
        changes["pwl_loss"] = args.pwl_loss if args.pwl_loss is not None else args.pwl_gain
    elif args.pwl_gain is not None or args.pwl_loss is not None:
        raise UserError("--pwl-gain/--pwl-loss need --weighting pwl")
    return base.replace(**changes) if changes else base


def _value(args: argparse.Namespace) -> int:
    from cptmarl.cpt import certainty_equivalent, cpt_value, decision_weights

    params = _params(args)
    value = cpt_value(args.outcomes, args.probs, params)
    dw = decision_weights(args.outcomes, args.probs, params)
    ce = certainty_equivalent(args.outcomes, args.probs, params)
    ev = sum(x * p for x, p in zip(args.outcomes, args.probs, strict=True))
    pairs = list(zip(dw.outcomes.tolist(), dw.weights.tolist(), strict=True))
    if args.json:
        out = {
            "params": params.to_dict(),
            "outcomes": args.outcomes,
            "probs": args.probs,
            "cpt_value": value,
            "decision_weights": [[x, w] for x, w in pairs],
            "certainty_equivalent": ce,
            "expected_value": ev,
        }
        print(json.dumps(out))
        return 0
    p = params
    desc = f"alpha={p.alpha:g} beta={p.beta:g} lambda={p.lam:g} weighting={p.weighting}"
    if p.weighting in ("tk", "prelec"):
        desc += f" gamma={p.gamma:g} delta={p.delta:g}"
    if p.ref != 0.0:
        desc += f" ref={p.ref:g}"
    print(f"parameters:            {desc}")
    print(f"expected value:        {ev:.12g}")
    print(f"CPT value:             {value:.12g}")
    print(f"certainty equivalent:  {ce:.12g}")
    print("decision weights (outcome: weight, from the worst outcome up):")
    for x, w in pairs:
        print(f"  {x:>14.12g}: {w:.12g}")
    return 0
