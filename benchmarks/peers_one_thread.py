"""The one-thread ratios of a `make bench-peers` table (read from standard input).

run.sh compares each system's best run at any thread count; the issue also asks for the ratios
with every system on one torch thread. This reads the table rows ``| name_tT_rR | collect |
train | total |``, keeps the best (least total) round per system at T = 1, and prints the ratios.
"""

from __future__ import annotations

import re
import sys


def main() -> None:
    best: dict[str, float] = {}
    for line in sys.stdin:
        m = re.match(
            r"\| (cptmarl5?|torchrl|benchmarl)_t1_r\d+ \| [\d.]+ \| [\d.]+ \| ([\d.]+) \|", line
        )
        if m:
            system, total = m.group(1), float(m.group(2))
            best[system] = min(best.get(system, total), total)
    if "cptmarl" not in best:
        sys.exit("no one-thread cptmarl rows in the input")
    for peer in ("torchrl", "benchmarl"):
        if peer in best:
            print(
                f"one thread: {peer} / cptmarl per iteration: {best[peer] / best['cptmarl']:.2f}x"
            )
            if "cptmarl5" in best:
                ratio = 5 * best[peer] / best["cptmarl5"]
                what = "x5 / cptmarl 5 stacked seeds per seed-iteration"
                print(f"one thread: {peer} {what}: {ratio:.2f}x")


if __name__ == "__main__":
    main()
