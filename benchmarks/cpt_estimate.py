"""Benchmark cptmarl.cpt.cpt_estimate against torch.sort alone and a direct segment sum.

    python benchmarks/cpt_estimate.py [--threads 1] [--out benchmarks/results/cpt_estimate.md]

For each shape [rows, B] (float32 samples, tk92 parameters) it times:

- ``torch.sort``: sorting the rows alone (the floor: the estimator needs one sort);
- ``cpt_estimate`` (default: with the finiteness check, which costs one sync), without the
  check, with a mask (row-varying counts), and with stacked per-row tensor parameters ``[G, 1]``;
- ``segment sum``: a direct implementation of the paper's §4.3 ``compute_cpt_integral`` written
  here, per row: the unique utility thresholds, and for each threshold the fraction of samples
  beyond it (a broadcast comparison over samples x thresholds), O(B * unique) per row.

It checks that every variant gives the same value, and writes a markdown table.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import torch
from harness import calls_for, cpu_model, interleaved_best_of, write_results

from cptmarl.cpt import CPTParams, cpt_estimate, stack_params, utility, weight_gain, weight_loss

SHAPES = [(8, 128), (8, 1024), (64, 4096)]
TARGET = 4.0  # cpt_estimate within 4x of torch.sort alone


def segment_sum(samples: torch.Tensor, params: CPTParams) -> torch.Tensor:
    """CPT value per row by the direct per-threshold segment sum (no shared sort trick).

    Gains: thresholds 0 = z_0 < z_1 < ... < z_k are the distinct positive utilities;
    C+ = sum_j (z_j - z_{j-1}) * w+(#{u >= z_j} / n). Losses likewise on -u for u < 0.
    """
    out = []
    for row in samples:
        u = utility(row, params)
        n = u.numel()
        c = u.new_zeros(())
        for sign, w in ((1.0, weight_gain), (-1.0, weight_loss)):
            v = sign * u
            z = torch.unique(v[v > 0])  # sorted distinct thresholds
            if z.numel() == 0:
                continue
            frac = (v.unsqueeze(0) >= z.unsqueeze(1)).sum(dim=1).to(u.dtype) / n
            widths = torch.diff(z, prepend=z.new_zeros(1))
            c = c + sign * (widths * w(frac, params)).sum()
        out.append(c)
    return torch.stack(out)


def bench(fns: dict[str, object], min_time: float = 0.1, repeats: int = 9) -> dict[str, float]:
    """Seconds per call of each function: the best of ``repeats`` interleaved rounds, each
    running every function for about ``min_time`` (the best round is the least disturbed)."""
    calls = [calls_for(fn, min_time) for fn in fns.values()]
    return dict(zip(fns, interleaved_best_of(list(fns.values()), calls, repeats, 0), strict=True))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads (default 1)")
    ap.add_argument("--out", default="benchmarks/results/cpt_estimate.md")
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    dev = torch.device(args.device)
    sync = torch.cuda.synchronize if dev.type == "cuda" else (lambda: None)
    params = CPTParams.tk92()
    gen = torch.Generator().manual_seed(0)

    rows = []
    for shape in SHAPES:
        x = (torch.randn(shape, generator=gen) * 10).to(dev)
        mask = (torch.rand(shape, generator=gen) < 0.7).to(dev)
        stacked = stack_params([params] * shape[0], device=dev)
        # Same answers (float64 for the comparison).
        x64 = x.double()
        ref = segment_sum(x64.cpu(), params)
        got = cpt_estimate(x64, params).cpu()
        assert torch.allclose(got, ref, rtol=1e-9, atol=1e-9), (got - ref).abs().max()
        assert torch.allclose(cpt_estimate(x, stacked).cpu(), got.float(), rtol=1e-4, atol=1e-4)

        def synced(fn):
            def call():
                fn()
                sync()

            return call

        t = bench(
            {
                "sort": synced(lambda x=x: torch.sort(x, dim=-1)),
                "est": synced(lambda x=x: cpt_estimate(x, params)),
                "nochk": synced(lambda x=x: cpt_estimate(x, params, check_finite=False)),
                "mask": synced(lambda x=x, m=mask: cpt_estimate(x, params, mask=m)),
                "stack": synced(lambda x=x, s=stacked: cpt_estimate(x, s)),
            }
        )
        t_sort, t_est, t_nochk, t_mask, t_stack = (
            t[k] for k in ("sort", "est", "nochk", "mask", "stack")
        )
        xc = x.cpu()
        reps = 1 if shape[1] >= 4096 else 3
        t_seg = bench({"seg": lambda xc=xc: segment_sum(xc, params)}, 0.0, reps)["seg"]
        rows.append((shape, t_sort, t_est, t_nochk, t_mask, t_stack, t_seg))
        print(
            f"{shape}: sort {t_sort * 1e6:.1f} us, cpt_estimate {t_est * 1e6:.1f} us "
            f"({t_est / t_sort:.2f}x sort), segment sum {t_seg * 1e6:.0f} us",
            flush=True,
        )

    us = lambda t: f"{t * 1e6:,.1f}"  # noqa: E731
    cmd = " ".join(
        ["OMP_NUM_THREADS=" + os.environ.get("OMP_NUM_THREADS", "unset"), "python", *sys.argv]
    )
    lines = [
        "# `cpt_estimate` benchmark",
        "",
        f"Command: `{cmd}`  ",
        f"Machine: {cpu_model()}, {os.cpu_count()} logical CPUs, {platform.system()} "
        f"{platform.release()}; Python {platform.python_version()}, torch {torch.__version__}, "
        f"{torch.get_num_threads()} intra-op thread(s); device {dev}.  ",
        f"Date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; load average at the end "
        f"{', '.join(f'{v:.2f}' for v in os.getloadavg())} (other processes share the CPUs).  ",
        "Samples: float32 `randn * 10`; parameters tk92 (Python floats unless stated). "
        "Times: microseconds per call, best of 9 interleaved rounds of about 0.1 s each "
        "(segment sum: best of 3 calls, 1 at 64x4096).",
        "",
        "| shape | torch.sort | cpt_estimate | ratio to sort | no finiteness check "
        "| masked (70% kept) | stacked tensor params [G,1] | segment sum (§4.3, direct) "
        "| segment sum / cpt_estimate |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for shape, t_sort, t_est, t_nochk, t_mask, t_stack, t_seg in rows:
        lines.append(
            f"| {shape[0]}x{shape[1]} | {us(t_sort)} | {us(t_est)} | {t_est / t_sort:.2f}x "
            f"| {us(t_nochk)} | {us(t_mask)} | {us(t_stack)} | {us(t_seg)} "
            f"| {t_seg / t_est:,.0f}x |"
        )
    worst = max(r[2] / r[1] for r in rows)
    verdict = "met" if worst <= TARGET else "MISSED"
    lines += [
        "",
        f"Target: `cpt_estimate` within {TARGET:g}x of `torch.sort` alone: **{verdict}** "
        f"(worst ratio {worst:.2f}x).",
        "",
        "Notes: the weighting functions are evaluated once per row on the B+1 grid "
        "probabilities k/B (and cached across calls when the weighting parameters are Python "
        "floats); the rest is one sort and a few elementwise kernels. At 8x128 the cost is "
        "kernel-launch overhead (about a dozen small ops), at larger sizes the sort dominates. "
        "The segment-sum baseline loops over rows in Python and compares every sample with "
        "every distinct threshold, O(B^2) per row. The masked and stacked-tensor variants "
        "evaluate w+ and w- per row on its own grid k/n (row-varying n, or per-row gamma/delta; "
        "nothing to cache): about 30 more small kernels, which shows at 8x128 and costs "
        "1.2-1.6x at the larger shapes.",
        "",
    ]
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_results(out, lines, echo=False)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
