"""The matmul floor of a piece of torch code: record its GEMMs, then time them alone.

:func:`record_matmuls` runs a function once under a dispatch mode that sees every aten op,
backward included, and keeps the matrix products (``mm``, ``addmm``, ``bmm``, ``baddbmm``) with
their input shapes and strides. :func:`replay_seconds` times the same products on fresh random
inputs laid out the same way (a transposed operand stays transposed), with nothing else between
them. The ratio of the code's time to that is how far it is from its matmul limit.
"""

from __future__ import annotations

import queue
import time
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing import get_context
from typing import Any

import torch
from torch.utils._python_dispatch import TorchDispatchMode

_aten = torch.ops.aten
MATMULS = (_aten.mm, _aten.addmm, _aten.bmm, _aten.baddbmm)


@dataclass(frozen=True)
class MatmulCall:
    op: Any  # an aten overload, e.g. aten.bmm.default
    inputs: tuple  # (shape, stride, dtype) per tensor argument, the value otherwise
    kwargs: dict

    @property
    def flops(self) -> int:
        """Multiply-adds x 2 of the product (bias additions not counted)."""
        shapes = [a[0] for a in self.inputs if isinstance(a, tuple) and len(a) == 3]
        x, w = shapes[-2], shapes[-1]  # the two factors are the last two tensor arguments
        batch = x[0] if len(x) == 3 else 1
        return 2 * batch * x[-2] * x[-1] * w[-1]

    def __reduce__(self):
        # aten overloads do not pickle; their names do (for replays in other processes)
        name = self.op.overloadpacket.__name__, self.op._overloadname
        return _call_from_names, (name, self.inputs, self.kwargs)


def _call_from_names(name: tuple[str, str], inputs: tuple, kwargs: dict) -> MatmulCall:
    packet, overload = name
    return MatmulCall(getattr(getattr(_aten, packet), overload), inputs, kwargs)


class _Recorder(TorchDispatchMode):
    def __init__(self) -> None:
        super().__init__()
        self.calls: list[MatmulCall] = []
        self.ops = 0

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        self.ops += 1
        if func.overloadpacket in MATMULS:
            spec = tuple(
                (tuple(a.shape), a.stride(), a.dtype) if isinstance(a, torch.Tensor) else a
                for a in args
            )
            self.calls.append(MatmulCall(func, spec, dict(kwargs)))
        return func(*args, **kwargs)


def record_matmuls(fn: Callable[[], Any]) -> tuple[list[MatmulCall], int]:
    """Run ``fn`` once; returns its matrix products and the number of aten ops it ran."""
    rec = _Recorder()
    with rec:
        fn()
    return rec.calls, rec.ops


def replay_pass(calls: list[MatmulCall]) -> Callable[[], None]:
    """One pass over ``calls`` on random inputs of the same layout (allocated once, here)."""
    g = torch.Generator().manual_seed(0)
    prepared = []
    for c in calls:
        args = [
            torch.empty_strided(a[0], a[1], dtype=a[2]).normal_(generator=g)
            if isinstance(a, tuple) and len(a) == 3
            else a
            for a in c.inputs
        ]
        prepared.append((c.op, args, c.kwargs))

    def one_pass() -> None:
        for op, args, kwargs in prepared:
            op(*args, **kwargs)

    return one_pass


def replay_seconds(calls: list[MatmulCall], repeats: int = 200, rounds: int = 5) -> float:
    """Seconds one pass over ``calls`` takes on random inputs of the same layout (best round)."""
    return best_of(replay_pass(calls), repeats, rounds)


def interleaved_best_of(fns: list[Callable[[], Any]], repeats: int, rounds: int = 5) -> list[float]:
    """:func:`best_of` for several functions at once, their rounds taken in turn (round 1 of
    each, then round 2 of each, ...), so that every function is timed across the same stretch
    of the machine's time: on a host whose speed drifts, one timed after another would compare
    a fast minute with a slow one."""
    for fn in fns:
        for _ in range(10):
            fn()
    best = [float("inf")] * len(fns)
    for _ in range(rounds):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            for _ in range(repeats):
                fn()
            best[i] = min(best[i], (time.perf_counter() - t0) / repeats)
    return best


def best_of(fn: Callable[[], Any], repeats: int, rounds: int = 5) -> float:
    """Best mean seconds per call over ``rounds`` rounds of ``repeats`` calls (after a warm-up):
    the least disturbed estimate, used on both sides of a ratio."""
    return interleaved_best_of([fn], repeats, rounds)[0]


def _replay_in_turn(call_sets, repeats, rounds, offset, start, results) -> None:
    """A worker of :func:`concurrent_best_of`: after the others are ready, ``rounds`` rounds
    over every set, beginning at set ``offset``; puts ``(t0, t1, set, seconds per pass)``
    samples on ``results``."""
    torch.set_num_threads(1)
    passes = [replay_pass(calls) for calls in call_sets]
    for fn in passes:
        for _ in range(10):
            fn()
    start.wait()
    samples, n = [], len(passes)
    for _ in range(rounds):
        for k in range(n):
            g = (offset + k) % n
            t0 = time.perf_counter()
            for _ in range(repeats):
                passes[g]()
            t1 = time.perf_counter()
            samples.append((t0, t1, g, (t1 - t0) / repeats))
    results.put(samples)


def concurrent_best_of(
    call_sets: list[list[MatmulCall]], repeats: int, rounds: int, jobs: int
) -> list[float]:
    """Seconds per pass of each set of GEMMs while ``jobs`` processes (one thread each) replay
    at once: every process takes all sets in turn (as :func:`interleaved_best_of`), process
    ``j`` beginning at set ``j * n / jobs`` so that different sets run side by side, as
    different runs train side by side. Per set, the best round among those that began and
    ended while every process was still replaying (monotonic clocks are shared by processes),
    so no set is timed on a machine that had a core to spare."""
    ctx = get_context("spawn")
    start, results = ctx.Barrier(jobs), ctx.Queue()
    n = len(call_sets)
    workers = [
        ctx.Process(
            target=_replay_in_turn,
            args=(call_sets, repeats, rounds, j * n // jobs, start, results),
        )
        for j in range(jobs)
    ]
    for w in workers:
        w.start()
    per_worker = []
    while len(per_worker) < jobs:
        try:
            per_worker.append(results.get(timeout=5.0))
        except queue.Empty:
            failed = [w.exitcode for w in workers if w.exitcode not in (None, 0)]
            if failed:
                raise RuntimeError(f"a replay process exited with code {failed[0]}") from None
    for w in workers:
        w.join()
    begin = max(s[0][0] for s in per_worker)
    end = min(s[-1][1] for s in per_worker)
    best = [float("inf")] * n
    for samples in per_worker:
        for t0, t1, g, seconds in samples:
            if begin <= t0 and t1 <= end:
                best[g] = min(best[g], seconds)
    missing = [g for g in range(n) if best[g] == float("inf")]
    if missing:
        raise RuntimeError(f"sets {missing} had no round while every process replayed; add rounds")
    return best
