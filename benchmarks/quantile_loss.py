"""The compiled quantile-Huber loss with its gradient: one loop over the atom pairs or two.

    python benchmarks/quantile_loss.py

Compiled updates of quantile critics use
``cptmarl.agents.distributional._pairwise_quantile_huber``, whose value is the loss and
whose gradient is its analytic gradient, both reductions of one pass over the ``M x M'`` pairs.
The form it replaced lets autograd differentiate the pairwise loss, which makes inductor loop
over the pairs a second time. Both are compiled as an update compiles them (``torch.func``,
``fullgraph``, ``cpp_wrapper``; value and gradient, as the update logs the loss), checked to
agree, and timed in interleaved rounds on one thread (best round). Writes
benchmarks/results/quantile_loss.md.
"""

from __future__ import annotations

import functools
import platform
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from harness import cpu_model, interleaved_rounds, paired_ratio, write_results  # noqa: E402

from cptmarl.agents.distributional import _pairwise_quantile_huber, quantile_levels  # noqa: E402

ROUNDS = 15  # interleaved rounds per arm: the host drifts by up to 1.6x between minutes
M = 64  # the casino's atoms (theory-casino-*) and the variant's default
SHAPES = ((10, 256, "the casino presets: 10 seeds x 256 rows"), (1, 1024, "1 seed x 1024 rows"))


def autograd_pairs(pred, target, taus, kappa):
    """The pairwise loss as autograd sees it: the gradient takes a second loop over the pairs."""
    u = target.unsqueeze(-2) - pred.unsqueeze(-1)
    a = u.abs()
    huber = torch.where(a <= kappa, 0.5 * u.square(), kappa * (a - 0.5 * kappa))
    weight = (taus.unsqueeze(-1) - (u < 0).to(u.dtype)).abs()
    return (weight * huber).mean(-1).sum(-1) / kappa


def compiled_grad(loss_fn, taus):
    def value_and_grad(pred, target):
        return torch.func.grad_and_value(lambda p: loss_fn(p, target, taus, 1.0).sum())(pred)

    return torch.compile(
        value_and_grad, fullgraph=True, dynamic=False, options={"cpp_wrapper": True}
    )


def main() -> None:
    torch.set_num_threads(1)
    taus = quantile_levels(M)
    rows = []
    for S, B, label in SHAPES:
        g = torch.Generator().manual_seed(0)
        pred, target = torch.randn(S, 1, B, M, generator=g), torch.randn(S, 1, B, M, generator=g)
        arms = {"one loop (shipped)": compiled_grad(_pairwise_quantile_huber, taus)}
        arms["autograd through the pairs"] = compiled_grad(autograd_pairs, taus)
        (g1, v1), (g2, v2) = (f(pred, target) for f in arms.values())
        torch.testing.assert_close(v1, v2)
        torch.testing.assert_close(g1, g2)
        calls = [functools.partial(f, pred, target) for f in arms.values()]
        rounds = interleaved_rounds(calls, repeats=50, rounds=ROUNDS, warmup=5)
        one, two = min(rounds[0]), min(rounds[1])
        paired = paired_ratio(rounds[1], rounds[0])
        rows.append(
            f"| {label} | {one * 1e3:.2f} | {two * 1e3:.2f} | {two / one:.2f}x | {paired:.2f}x |"
        )
        print(rows[-1], flush=True)
    lines = [
        "# Compiled quantile-Huber loss and gradient",
        "",
        "Command: `python benchmarks/quantile_loss.py`",
        f"Machine: {cpu_model()}, 1 torch thread, torch {torch.__version__}, "
        f"Python {platform.python_version()}",
        "",
        f"Loss and gradient of {M} predicted against {M} target atoms per row, compiled; best of "
        f"{ROUNDS} interleaved rounds of 50 calls, and the median of the rounds' ratios (paired: "
        "the figure the host's drift moves least). Values and gradients agree (`assert_close`).",
        "",
        "| rows | one loop (ms) | autograd through the pairs (ms) | speed-up, best rounds | "
        "speed-up, paired |",
        "|---|---|---|---|---|",
        *rows,
        "",
    ]
    out = Path(__file__).resolve().parent / "results" / "quantile_loss.md"
    write_results(out, lines, echo=False)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
