"""What every benchmark shares: interleaved timing rounds, paired ratios, the machine's CPU
and the writing of its results file.

Why interleaved: the hosts these run on drift in speed by the minute (up to 1.6x for the same
work, benchmarks/results/peers.md), so two arms timed one after another compare a fast minute
with a slow one. Each round times every arm once, in turn; a ratio is taken per round (paired)
or between best rounds, never between two separate runs.

Benchmarks import it as ``from harness import ...`` (each script puts this folder on
``sys.path``, as ``python benchmarks/<name>.py`` does).
"""

from __future__ import annotations

import os
import platform
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any


def interleaved_rounds(
    fns: list[Callable[[], Any]], repeats: int | Sequence[int], rounds: int = 5, warmup: int = 10
) -> list[list[float]]:
    """Mean seconds per call of each of ``fns`` in each of ``rounds`` rounds of ``repeats``
    calls (one count for all, or one per function; after ``warmup`` calls of each), the rounds
    taken in turn (round 1 of each, then round 2 of each, ...), so that every function is timed
    across the same stretch of the machine's time. Returns ``[function][round]``."""
    counts = [repeats] * len(fns) if isinstance(repeats, int) else list(repeats)
    if len(counts) != len(fns):
        raise ValueError(f"{len(counts)} repeat counts for {len(fns)} functions")
    for fn in fns:
        for _ in range(warmup):
            fn()
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(rounds):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            for _ in range(counts[i]):
                fn()
            times[i].append((time.perf_counter() - t0) / counts[i])
    return times


def calls_for(fn: Callable[[], Any], seconds: float) -> int:
    """How many calls of ``fn`` take about ``seconds`` (from one timed call after one
    untimed): a repeat count that gives fast and slow functions rounds of like length."""
    fn()
    t0 = time.perf_counter()
    fn()
    return max(1, int(seconds / max(time.perf_counter() - t0, 1e-7)))


def interleaved_best_of(
    fns: list[Callable[[], Any]], repeats: int | Sequence[int], rounds: int = 5, warmup: int = 10
) -> list[float]:
    """The best round of each of ``fns``, their rounds taken in turn
    (``interleaved_rounds``): the least disturbed estimate of each."""
    return [min(t) for t in interleaved_rounds(fns, repeats, rounds, warmup)]


def best_of(fn: Callable[[], Any], repeats: int, rounds: int = 5) -> float:
    """Best mean seconds per call over ``rounds`` rounds of ``repeats`` calls (after a warm-up)."""
    return interleaved_best_of([fn], repeats, rounds)[0]


def paired_ratio(num: Sequence[float], den: Sequence[float]) -> float:
    """Median over rounds of ``num[r] / den[r]``, two arms' times from the same rounds of
    ``interleaved_rounds``: a ratio of times taken side by side, which the host's drift moves
    less than a ratio of two best rounds that may come from different minutes."""
    return statistics.median(a / b for a, b in zip(num, den, strict=True))


def cpu_model() -> str:
    """The CPU's model name (from /proc/cpuinfo where there is one)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def write_results(path: Path | str, lines: Sequence[str], echo: bool = True) -> Path:
    """Write a results file (Markdown lines) atomically: a half-written file never replaces the
    committed one when a benchmark is stopped. Prints it too unless ``echo`` is False."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = "\n".join(lines).rstrip("\n") + "\n"
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)
    if echo:
        print(text, end="")
    return path
