"""The paper profile, trained with each run's matmul floor measured beside it.

    rm -rf /tmp/torchinductor_root
    python benchmarks/profile_beside_floors.py --out /work/paper-run8        # ~105 min, 2 cores
    python benchmarks/paper_profile.py --measured /work/paper-run8

Why: ``benchmarks/paper_profile.py`` measures the floors in the minutes after a reproduction,
and on a VM whose speed drifts by the minute the same run came out 1.33x, 1.55x and 1.64x floors
measured at three times of one night. Here the floor is measured while the run's neighbours
train, on the same host in the same minutes.

This is ``cptmarl reproduce --profile paper --jobs N --out DIR`` (the library's ``reproduce``:
the same runs, budgets, seeds and training code, the same directory) with one change: in each
run's own process, just before training it and again just after, the run's update GEMMs are
replayed alone (``benchmarks/gemm_replay.py``: one update recorded from a throwaway eager copy of
the run's config after one iteration of rollouts, as ``paper_profile.py`` records it), while the
other jobs train theirs. Each run's ``runs/<preset>/matmul_floor.json`` keeps both (seconds per
update, best of ``--rounds`` rounds), which ``paper_profile.py --measured`` reads. The replays
lie outside the runs' measured iterations (``wall_s``); with one recording and two replays of
about 4 s per run they add a few minutes to the profile's wall time. A finished run is kept
as ``cptmarl reproduce`` keeps it; a resumed one is measured again.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from gemm_replay import best_of, replay_pass  # noqa: E402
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


@dataclasses.dataclass(frozen=True)
class BesideTrain:
    """A ``train_fn`` for ``reproduce``: the run's floor replayed before and after training it."""

    rounds: int = 5
    seconds: float = 4.0

    def __call__(self, config, out_dir: Path, resume: bool = False, progress: bool = True):
        torch.set_num_threads(1)  # the replays' one thread; train sets the run's own count
        calls, gflop = record_config_update(config)
        t_before = time.time()
        before = replay_best(calls, self.rounds, self.seconds)
        result = train(config, out_dir, resume=resume, progress=progress)
        torch.set_num_threads(1)
        after = replay_best(calls, self.rounds, self.seconds)
        record = {
            "matmuls_per_update_s": {"before": before, "after": after},
            "gflop_per_update": round(gflop, 4),
            "measured_at": {"before": round(t_before), "after": round(time.time())},
            "rounds": self.rounds,
            "seconds_per_replay": self.seconds,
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
    args = parser.parse_args()
    if args.rounds < 1 or not args.seconds > 0:
        sys.exit(f"--rounds must be >= 1 and --seconds > 0, got {args.rounds} and {args.seconds}")
    try:
        reproduce(
            args.out,
            profile=args.profile,
            only=args.only,
            jobs=args.jobs,
            train_fn=BesideTrain(rounds=args.rounds, seconds=args.seconds),
        )
    except UserError as exc:  # a bad --profile, --only, --jobs or --out: one line
        sys.exit(str(exc))


if __name__ == "__main__":
    main()
