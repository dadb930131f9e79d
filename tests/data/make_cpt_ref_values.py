"""Generate tests/data/cpt_reference_ref_values.json: exact CPT values with a reference point.

    python tests/data/make_cpt_ref_values.py      # needs only mpmath (a torch dependency)

Independent of cptmarl: every number is computed here from the definition with mpmath at 50
significant digits, by two methods that share nothing but the weighting and utility formulas:

A. the rank-dependent sum over the distinct outcomes sorted by value: gains (x >= ref) weighted
   w+(P(X >= x)) - w+(P(X > x)) from the best down, losses w-(P(X <= x)) - w-(P(X < x)) from
   the worst up, each times u(x - ref);
B. the Choquet integral
   C = int_0^inf w+(P(u(X - ref) > z)) dz - int_0^inf w-(P(u(X - ref) < -z)) dz,
   integrated numerically (mpmath.quad, split at the utility levels) from the tail functions.

The sample cases apply the Prashanth et al. quantile estimator to the sorted samples, written
per position (C+ and C- separately), and check it against method A on the empirical lottery.
The script stops if A and B (or the estimator and A) differ by more than 1e-30 relative.
"""

from __future__ import annotations

import json
from pathlib import Path

import mpmath as mp

mp.mp.dps = 50
OUT = Path(__file__).with_name("cpt_reference_ref_values.json")

PARAMS = {
    "tk92": dict(alpha="0.88", beta="0.88", lam="2.25", kind="tk", gp="0.61", gm="0.69"),
    "tag_moderate": dict(alpha="0.9", beta="0.6", lam="1.5", kind="tk", gp="0.69", gm="0.61"),
    "prelec": dict(alpha="0.88", beta="0.88", lam="2.25", kind="prelec", gp="0.65", gm="0.75"),
    "identity": dict(alpha="1", beta="1", lam="1", kind="identity", gp="1", gm="1"),
}
LOTTERIES = {
    "coin_pm100": (["100", "-100"], ["1/2", "1/2"]),
    "gain_100_0": (["100", "0"], ["1/2", "1/2"]),
    "longshot_5000": (["5000", "0"], ["1/1000", "999/1000"]),
    "three_losses": (["-100", "-50", "-10"], ["1/5", "3/10", "1/2"]),
    "five_mixed": (["-40", "-5", "0", "15", "80"], ["1/10", "1/5", "1/5", "3/10", "1/5"]),
    "auction_win_lose": (["30", "0"], ["1/4", "3/4"]),
    "sure_25": (["25"], ["1"]),
}
REFS = ["10", "-20", "37.5", "0"]
SAMPLES = {
    "mixed_10": ["12", "-3.5", "7.25", "0", "-15", "3", "22.5", "-1", "5.5", "-8"],
    "ties_8": ["5", "5", "-2", "10", "5", "-2", "0", "20"],
}


def num(s: str) -> mp.mpf:
    return mp.mpf(mp.fraction(*map(int, s.split("/")))) if "/" in s else mp.mpf(s)


def w(p: mp.mpf, kind: str, g: mp.mpf) -> mp.mpf:
    if p <= 0:
        return mp.mpf(0)
    if p >= 1:
        return mp.mpf(1)
    if kind == "tk":
        return p**g / (p**g + (1 - p) ** g) ** (1 / g)
    if kind == "prelec":
        return mp.e ** (-((-mp.log(p)) ** g))
    return p


def u(x: mp.mpf, pr: dict) -> mp.mpf:
    if x >= 0:
        return x ** num(pr["alpha"]) if x > 0 else mp.mpf(0)
    return -num(pr["lam"]) * (-x) ** num(pr["beta"])


def u_inv(v: mp.mpf, pr: dict) -> mp.mpf:
    if v >= 0:
        return v ** (1 / num(pr["alpha"]))
    return -((-v / num(pr["lam"])) ** (1 / num(pr["beta"])))


def merged(xs, ps):
    d: dict = {}
    for x, p in zip(xs, ps, strict=True):
        d[x] = d.get(x, mp.mpf(0)) + p
    return sorted(d.items())


def method_a(xs, ps, pr, ref):
    """Rank-dependent sum; returns (C, [(x, pi)])."""
    kind, gp, gm = pr["kind"], num(pr["gp"]), num(pr["gm"])
    lot = merged(xs, ps)
    weights = []
    for x, _ in lot:
        if x >= ref:
            ge = sum(q for y, q in lot if y >= x)
            gt = sum(q for y, q in lot if y > x)
            pi = w(ge, kind, gp) - w(gt, kind, gp)
        else:
            le = sum(q for y, q in lot if y <= x)
            lt = sum(q for y, q in lot if y < x)
            pi = w(le, kind, gm) - w(lt, kind, gm)
        weights.append((x, pi))
    c = sum(pi * u(x - ref, pr) for x, pi in weights)
    return c, weights


def method_b(xs, ps, pr, ref):
    """Choquet integral of the utility's tail functions, integrated numerically."""
    kind, gp, gm = pr["kind"], num(pr["gp"]), num(pr["gm"])
    us = [(u(x - ref, pr), p) for x, p in zip(xs, ps, strict=True)]
    levels_g = sorted({v for v, _ in us if v > 0})
    levels_l = sorted({-v for v, _ in us if v < 0})

    def tail_g(z):
        return w(sum(p for v, p in us if v > z), kind, gp)

    def tail_l(z):
        return w(sum(p for v, p in us if v < -z), kind, gm)

    c_plus = mp.quad(tail_g, [0, *levels_g]) if levels_g else mp.mpf(0)
    c_minus = mp.quad(tail_l, [0, *levels_l]) if levels_l else mp.mpf(0)
    return c_plus - c_minus


def estimator(samples, pr, ref):
    """Quantile estimator over the sorted samples; returns (C, C+, C-)."""
    kind, gp, gm = pr["kind"], num(pr["gp"]), num(pr["gm"])
    xs = sorted(samples)
    n = len(xs)
    c_plus = c_minus = mp.mpf(0)
    for i, x in enumerate(xs, start=1):
        v = u(x - ref, pr)
        up, um = max(v, mp.mpf(0)), max(-v, mp.mpf(0))
        c_plus += up * (w(mp.mpf(n + 1 - i) / n, kind, gp) - w(mp.mpf(n - i) / n, kind, gp))
        c_minus += um * (w(mp.mpf(i) / n, kind, gm) - w(mp.mpf(i - 1) / n, kind, gm))
    return c_plus - c_minus, c_plus, c_minus


def rel(a, b):
    return abs(a - b) / max(mp.mpf(1), abs(b))


def main() -> None:
    cases, sample_cases = [], []
    for pname, pr in PARAMS.items():
        for lname, (xs_s, ps_s) in LOTTERIES.items():
            xs, ps = [num(x) for x in xs_s], [num(p) for p in ps_s]
            for ref_s in REFS:
                ref = num(ref_s)
                c, weights = method_a(xs, ps, pr, ref)
                c_b = method_b(xs, ps, pr, ref)
                assert rel(c_b, c) < mp.mpf("1e-30"), (pname, lname, ref_s, c, c_b)
                cases.append(
                    {
                        "params": pname,
                        "lottery": lname,
                        "ref": float(ref),
                        "cpt_value": float(c),
                        "cpt_value_str": mp.nstr(c, 30),
                        "certainty_equivalent": float(ref + u_inv(c, pr)),
                        "decision_weights": [[float(x), float(pi)] for x, pi in weights],
                        "rel_diff_A_B": float(rel(c_b, c)),
                    }
                )
        for sname, s_s in SAMPLES.items():
            s = [num(x) for x in s_s]
            for ref_s in REFS:
                ref = num(ref_s)
                c, c_plus, c_minus = estimator(s, pr, ref)
                c_a, _ = method_a(s, [mp.mpf(1) / len(s)] * len(s), pr, ref)
                assert rel(c_a, c) < mp.mpf("1e-30"), (pname, sname, ref_s)
                sample_cases.append(
                    {
                        "params": pname,
                        "samples": sname,
                        "ref": float(ref),
                        "value": float(c),
                        "c_plus": float(c_plus),
                        "c_minus": float(c_minus),
                        "value_str": mp.nstr(c, 30),
                    }
                )
    out = {
        "description": (
            "CPT values relative to a reference point ref (u(x - ref); x >= ref is a gain), "
            "mpmath 50 digits; generated by make_cpt_ref_values.py (methods A and B agree to "
            "1e-30). Tolerance: relative 1e-9, absolute 1e-9 below 1."
        ),
        "parameter_sets": {
            k: {
                "alpha": float(num(v["alpha"])),
                "beta": float(num(v["beta"])),
                "lam": float(num(v["lam"])),
                "gamma": float(num(v["gp"])),
                "delta": float(num(v["gm"])),
                "weighting": v["kind"],
            }
            for k, v in PARAMS.items()
        },
        "lotteries": {
            k: {"outcomes": [float(num(x)) for x in xs], "probs": [float(num(p)) for p in ps]}
            for k, (xs, ps) in LOTTERIES.items()
        },
        "samples": {k: [float(num(x)) for x in v] for k, v in SAMPLES.items()},
        "cases": cases,
        "sample_cases": sample_cases,
    }
    OUT.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {OUT} ({len(cases)} lottery cases, {len(sample_cases)} sample cases)")


if __name__ == "__main__":
    main()
