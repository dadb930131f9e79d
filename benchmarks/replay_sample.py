"""Time the replay's sampling (``sample_batches``) beside one learner update, per batch.

Fills a buffer with runner-like rollouts (``E`` copies, episodes of ``steps`` steps, each
iteration's last step a cut), then times an iteration's sampling: ``updates`` batches of
``batch`` rows per seed, gathered as the runner gathers them. Runs against whichever
``cptmarl`` is importable, so the same script times the layout before observations were stored
once (``PYTHONPATH=<old checkout>/src``) and after::

    OMP_NUM_THREADS=1 python benchmarks/replay_sample.py --agents 3 24
"""

from __future__ import annotations

import argparse
import inspect
import statistics
import time

import torch

from cptmarl.agents.replay import ReplayBuffer


def filled(S: int, N: int, D: int, A: int, capacity: int, rows: int, E: int = 10, steps=100):
    buf = ReplayBuffer(S, capacity, N, D, A)
    takes_last = "last" in inspect.signature(buf.add).parameters
    g = torch.Generator().manual_seed(0)
    obs = torch.rand(S, E, N, D, generator=g)
    ids = torch.arange(E).expand(S, E).clone()
    for t in range(rows // E):
        nxt = torch.rand(S, E, N, D, generator=g)
        end = torch.full((S, E), (t + 1) % steps == 0)
        kw = {"last": bool(end[0, 0])} if takes_last else {}
        buf.add(obs, torch.rand(S, E, N, A), torch.rand(S, E, N), nxt, end, end, ids, **kw)
        if bool(end[0, 0]):
            buf.finish_episodes(end, ids, torch.rand(S, E, N))
            ids = ids + E
            obs = torch.rand(S, E, N, D, generator=g)
        else:
            obs = nxt
    return buf


def sample_s(buf, S: int, updates: int, batch: int, repeats: int) -> float:
    gens = [torch.Generator().manual_seed(s) for s in range(S)]
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for b in buf.sample_batches(updates, batch, gens):
            b.next_obs.sum()  # touch the batch as an update would
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--agents", type=int, nargs="+", default=[3, 24])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--rows", type=int, default=20_000, help="rows stored per seed")
    ap.add_argument("--updates", type=int, default=100)
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument(
        "--capacity",
        type=int,
        default=20_000,
        help="buffer_size (the layout before allocates all of it)",
    )
    args = ap.parse_args()
    torch.set_num_threads(1)
    layout = "obs once" if "has_final" in inspect.getsource(ReplayBuffer) else "obs + next_obs"
    print(f"| agents | layout | ms per iteration's sampling ({args.updates} x {args.batch}) |")
    print("| --- | --- | --- |")
    for N in args.agents:
        D = 4 + 2 * N + 2 * (N - 1)  # spread with N landmarks: own vel, pos, landmarks, others
        buf = filled(args.seeds, N, D, 5, args.capacity, args.rows)
        ms = [1e3 * sample_s(buf, args.seeds, args.updates, args.batch, 1) for _ in range(3)]
        best = 1e3 * sample_s(buf, args.seeds, args.updates, args.batch, args.repeats)
        print(f"| {N} | {layout} | {best:.1f} (median of 3 singles {statistics.median(ms):.1f}) |")


if __name__ == "__main__":
    main()
