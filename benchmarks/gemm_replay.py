"""The matmul floor of a piece of torch code: record its GEMMs, then time them alone.

``record_matmuls`` runs a function once under a dispatch mode that sees every aten op,
backward included, and keeps the matrix products (``mm``, ``addmm``, ``bmm``, ``baddbmm``) with
their input shapes and strides. ``replay_pass`` repeats the same products on fresh random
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


def _timed(passes, g: int, repeats: int) -> tuple[float, float, int, float]:
    """``repeats`` passes of replay ``g``: ``(t0, t1, g, seconds per pass)``."""
    t0 = time.perf_counter()
    for _ in range(repeats):
        passes[g]()
    t1 = time.perf_counter()
    return t0, t1, g, (t1 - t0) / repeats


def _timed_round(passes, repeats, offset) -> list[tuple[float, float, int, float]]:
    """Every replay in turn, beginning at ``offset`` (``_timed`` of each)."""
    n = len(passes)
    return [_timed(passes, (offset + k) % n, repeats) for k in range(n)]


def _replay_worker(call_sets, repeats, offset, commands, results, start, finished) -> None:
    """A process of ``alone_and_busy_best_of``. Per ``"alone"`` command, one timed round;
    per ``"busy"`` command, one timed round beginning at set ``offset`` once every process is
    ready, then more passes (timed too) until every process has finished its round, so that
    no process's round runs beside an idle core."""
    torch.set_num_threads(1)
    passes = [replay_pass(calls) for calls in call_sets]
    for fn in passes:
        for _ in range(10):
            fn()
    results.put(None)  # ready
    while (command := commands.get()) != "stop":
        if command == "alone":
            results.put(_timed_round(passes, repeats, 0))
            continue
        start.wait()
        samples = _timed_round(passes, repeats, offset)
        with finished.get_lock():
            finished.value += 1
        k = offset
        while finished.value < start.parties:
            samples.append(_timed(passes, k, repeats))
            k = (k + 1) % len(passes)
        results.put(samples)


def alone_and_busy_best_of(
    call_sets: list[list[MatmulCall]], repeats: int, rounds: int, jobs: int
) -> tuple[list[float], list[float] | None]:
    """Seconds per pass of each set of GEMMs (one thread), alone and with ``jobs`` processes
    replaying at once; the second is None for ``jobs`` = 1.

    The two are taken in turn, round by round, so that a host whose speed drifts moves both
    alike: a round alone (one process replays every set in turn, the others wait idle), then a
    busy round (every process replays every set in turn at once, process ``j`` beginning at set
    ``j * n / jobs`` so that different sets run side by side, as different runs train side by
    side). Per set, the best round; a busy one counts only if it began after every process had
    begun and ended before the first had stopped (monotonic clocks are shared by processes).
    """
    ctx = get_context("spawn")
    n = len(call_sets)
    start, finished, results = ctx.Barrier(jobs), ctx.Value("i", 0), ctx.Queue()
    commands = [ctx.Queue() for _ in range(jobs)]
    workers = [
        ctx.Process(
            target=_replay_worker,
            args=(call_sets, repeats, j * n // jobs, commands[j], results, start, finished),
        )
        for j in range(jobs)
    ]
    for w in workers:
        w.start()

    def gather(count: int) -> list:
        got = []
        while len(got) < count:
            try:
                got.append(results.get(timeout=5.0))
            except queue.Empty:
                failed = [w.exitcode for w in workers if w.exitcode not in (None, 0)]
                if failed:
                    raise RuntimeError(f"a replay process exited with code {failed[0]}") from None
        return got

    alone, busy = [float("inf")] * n, [float("inf")] * n
    try:
        gather(jobs)  # every process has prepared its replays
        for _ in range(rounds):
            commands[0].put("alone")
            for _, _, g, seconds in gather(1)[0]:
                alone[g] = min(alone[g], seconds)
            if jobs == 1:
                continue
            finished.value = 0
            for c in commands:
                c.put("busy")
            per_worker = gather(jobs)
            begin = max(s[0][0] for s in per_worker)
            end = min(s[-1][1] for s in per_worker)
            for samples in per_worker:
                for t0, t1, g, seconds in samples:
                    if begin <= t0 and t1 <= end:
                        busy[g] = min(busy[g], seconds)
    finally:
        start.abort()  # a process still waiting for a dead one's round gives up
        for c in commands:
            c.put("stop")
        for w in workers:
            w.join(timeout=60)
            if w.is_alive():
                w.terminate()
    if jobs == 1:
        return alone, None
    missing = [g for g in range(n) if busy[g] == float("inf")]
    if missing:
        raise RuntimeError(f"sets {missing} had no busy round inside the window; add rounds")
    return alone, busy
