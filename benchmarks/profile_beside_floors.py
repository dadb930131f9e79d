"""The paper profile, trained with each run's matmul floor measured beside it.

    rm -rf /tmp/torchinductor_root
    python benchmarks/profile_beside_floors.py --out /work/paper-run9        # ~110 min, 2 cores
    python benchmarks/paper_profile.py --measured /work/paper-run9

Why: ``benchmarks/paper_profile.py`` measures the floors in the minutes after a reproduction,
and on a VM whose speed drifts by the minute the same run came out 1.33x, 1.55x and 1.64x floors
measured at three times of one night. Here the floor is measured while the run's neighbours
train, on the same host in the same minutes.

This is ``cptmarl reproduce --profile paper --jobs N --out DIR`` (the library's ``reproduce``:
the same runs, budgets, seeds and training code, the same directory) with two additions, both in
each run's own process while the other jobs train theirs. The run's update GEMMs (one update
recorded from a throwaway eager copy of the run's config after one iteration of rollouts, as
``paper_profile.py`` records it; replayed by ``benchmarks/gemm_replay.py``) are replayed:

- just before training it and again just after (best of ``--rounds`` rounds);
- after every ``--every``-th iteration (past the first two and any actor warm-up), as many
  passes as the iteration had updates, so that the iteration and its floor are timed in the
  same minute of the host (``train``'s ``on_iteration``, outside the iteration's ``wall_s``).

Each run's ``runs/<preset>/matmul_floor.json`` keeps both, which ``paper_profile.py
--measured`` reads. No replay lies inside a measured iteration; in the committed run the
replays beside every 10th iteration took 14.9 min of one core (about 7.5 min of wall time on 2
cores). A finished run is kept as ``cptmarl reproduce`` keeps it; a resumed one is measured
again.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from gemm_replay import replay_pass  # noqa: E402
from harness import best_of  # noqa: E402
from paper_profile import record_config_update  # noqa: E402

from cptmarl.errors import UserError  # noqa: E402
from cptmarl.reproduction.reproduce import available_cores, reproduce  # noqa: E402
from cptmarl.training.io import atomic_write_json  # noqa: E402
from cptmarl.training.runner import train  # noqa: E402

FLOOR_FILE = "matmul_floor.json"


def replay_best(calls: list, rounds: int, seconds: float) -> float:
    """Best seconds per pass over ``rounds`` rounds of about ``seconds`` / ``rounds`` each."""
    one_pass = replay_pass(calls)
    t0 = time.perf_counter()
    for _ in range(5):
        one_pass()
    per_pass = max((time.perf_counter() - t0) / 5, 1e-6)
    return best_of(one_pass, max(1, round(seconds / rounds / per_pass)), rounds)


@dataclasses.dataclass
class FloorsDuringRun:
    """An ``on_iteration`` for ``train``: after every ``every``-th iteration (iterations
    ``every // 2``, ``every // 2 + every``, ... past the first two and past the actor warm-up),
    the iteration's updates replayed as GEMMs only, in the run's process, so that the iteration
    and its floor are timed in the same minute of the host. ``samples`` keeps, per sampled
    iteration, its ``wall_s`` and ``cpu_s`` and the replay's seconds."""

    calls: list
    updates_per_iteration: int
    actor_warmup: int
    every: int = 10
    samples: list = dataclasses.field(default_factory=list)

    def __call__(self, trainer) -> None:
        it = trainer.iteration - 1  # the iteration just finished
        if it < max(2, self.actor_warmup) or it % self.every != self.every // 2:
            return
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        one_pass = replay_pass(self.calls)
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(self.updates_per_iteration):
            one_pass()
        floor_s, floor_cpu_s = time.perf_counter() - t0, time.process_time() - c0
        torch.set_num_threads(threads)
        row = trainer.rows[-1]
        self.samples.append(
            {
                "iteration": it,
                "wall_s": row["wall_s"],
                "cpu_s": row.get("cpu_s"),
                "floor_s": floor_s,
                "floor_cpu_s": floor_cpu_s,
            }
        )


@dataclasses.dataclass(frozen=True)
class BesideTrain:
    """A ``train_fn`` for ``reproduce``: the run's floor replayed before and after training it,
    and beside every ``every``-th iteration (``FloorsDuringRun``)."""

    rounds: int = 5
    seconds: float = 4.0
    every: int = 10

    def __call__(self, config, out_dir: Path, resume: bool = False, progress: bool = True):
        torch.set_num_threads(1)  # the replays' one thread; train sets the run's own count
        calls, gflop = record_config_update(config)
        during = FloorsDuringRun(
            calls, config.updates_per_iteration, config.actor_warmup, self.every
        )
        t_before = time.time()
        before = replay_best(calls, self.rounds, self.seconds)
        result = train(config, out_dir, resume=resume, progress=progress, on_iteration=during)
        torch.set_num_threads(1)
        after = replay_best(calls, self.rounds, self.seconds)
        record = {
            "matmuls_per_update_s": {"before": before, "after": after},
            "gflop_per_update": round(gflop, 4),
            "measured_at": {"before": round(t_before), "after": round(time.time())},
            "rounds": self.rounds,
            "seconds_per_replay": self.seconds,
            # a resumed run's samples cover only the iterations trained after the resume
            "during": {"every": self.every, "resumed": bool(resume), "samples": during.samples},
        }
        atomic_write_json(Path(out_dir) / FLOOR_FILE, record)
        return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="the reproduction's directory")
    parser.add_argument("--profile", default="paper")
    parser.add_argument("--only", nargs="+", default=None, help="figures, as for reproduce")
    parser.add_argument("--jobs", type=int, default=available_cores())
    parser.add_argument("--rounds", type=int, default=5, help="timed rounds per replay")
    parser.add_argument("--seconds", type=float, default=4.0, help="seconds per replay")
    parser.add_argument(
        "--every", type=int, default=10, help="a floor beside every N-th iteration (>= 2)"
    )
    args = parser.parse_args()
    if args.rounds < 1 or not args.seconds > 0 or args.every < 2:
        sys.exit(
            f"--rounds must be >= 1, --seconds > 0 and --every >= 2, got {args.rounds}, "
            f"{args.seconds} and {args.every}"
        )
    try:
        reproduce(
            args.out,
            profile=args.profile,
            only=args.only,
            jobs=args.jobs,
            train_fn=BesideTrain(rounds=args.rounds, seconds=args.seconds, every=args.every),
        )
    except UserError as exc:  # a bad --profile, --only, --jobs or --out: one line
        sys.exit(str(exc))


if __name__ == "__main__":
    main()
