"""A run's policy read back from its evaluation tables, for runs kept without checkpoints.

The committed reproductions keep each run's config, metrics and ``eval/`` files but no
checkpoints (they would be most of the repository's size). In one-shot games those tables hold
the whole policy: ``eval/bids.csv`` every agent's noise-free bid at each integer value
``0 .. v_max`` (the auction), ``eval/lottery.csv`` every agent's exposure (the lottery, whose
one observation is the case). Between two integer values a bid is interpolated linearly, so a
policy read this way can differ from the network by the curvature of its bid function within one
value unit; the report says which source it used.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import torch

from cptmarl.errors import UserError
from cptmarl.verify.grid import JointPolicy

#: The evaluation table that holds each env's policy: the whole of it in the one-shot envs;
#: the casino's exposures on theory check T6's grid of states (what its exact method reads).
TABLES = {"auction": "eval/bids.csv", "lottery": "eval/lottery.csv", "casino": "eval/policy.csv"}


def has_policy_table(run_dir: Path, env: str) -> bool:
    return env in TABLES and (Path(run_dir) / TABLES[env]).is_file()


def read_table(path: Path) -> list[dict[str, str]]:
    try:
        with path.open(newline="") as f:
            return list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise UserError(f"cannot read {str(path)!r}: {exc}") from None


def tabulated_joint_policy(
    run_dir: Path, env_name: str, seeds: list[int], names: list[str], action_width: int, env: Any
) -> JointPolicy:
    """The joint policy of every seed and agent from the run's evaluation table (module
    docstring): per-agent observations ``[E, d_j]`` -> actions ``[S, N, E, action_width]``."""
    path = Path(run_dir) / TABLES[env_name]
    rows = read_table(path)
    S, N = len(seeds), len(names)
    where = {(int(r["seed"]), r["agent"]): r for r in rows}
    try:
        if env_name == "auction":
            from cptmarl.envs.auction import bid_to_action

            values = sorted({float(r["value"]) for r in rows})
            table = torch.zeros(S, N, len(values), dtype=torch.float64)
            index = {v: k for k, v in enumerate(values)}
            for r in rows:
                s, j = seeds.index(int(r["seed"])), names.index(r["agent"])
                table[s, j, index[float(r["value"])]] = float(r["bid"])
            grid = torch.tensor(values, dtype=torch.float64)
            v_max = float(env.v_max)

            def joint(obs: list[torch.Tensor]) -> torch.Tensor:
                v = torch.stack([o[:, 0] for o in obs]).to(torch.float64) * v_max  # [N, E]
                k = torch.searchsorted(grid, v.contiguous()).clamp(1, len(grid) - 1)
                t = ((v - grid[k - 1]) / (grid[k] - grid[k - 1])).clamp(0.0, 1.0)
                lo = table.gather(2, (k - 1).unsqueeze(0).expand(S, -1, -1))
                hi = table.gather(2, k.unsqueeze(0).expand(S, -1, -1))
                bids = lo + t * (hi - lo)  # [S, N, E]
                act = bid_to_action(bids, v_max).float().unsqueeze(-1)
                return torch.nn.functional.pad(act, (0, action_width - 1))

            return joint
        from cptmarl.envs.lottery import exposure_to_action

        theta = torch.tensor(
            [[float(where[(s, n)]["exposure"]) for n in names] for s in seeds], dtype=torch.float32
        )

        def joint_lottery(obs: list[torch.Tensor]) -> torch.Tensor:
            E = obs[0].shape[0]
            act = exposure_to_action(theta).view(S, N, 1, 1).expand(S, N, E, 1)
            return torch.nn.functional.pad(act, (0, action_width - 1))

        return joint_lottery
    except (KeyError, ValueError, IndexError) as exc:
        raise UserError(
            f"{str(path)!r} does not hold every seed and agent of the run's config ({exc}); "
            "evaluate the run again"
        ) from None
