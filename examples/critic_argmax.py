"""Where a trained bidder's actor, its own critic and CPT theory put the bid (docs/learner.md,
"Why single seeds fail").

For a distributional auction run whose bidder 0 learns against fixed Bayes-Nash bidders::

    cptmarl train --config theory-br-cpt --seeds 30 31 --out runs/br
    python examples/critic_argmax.py runs/br

prints, per seed and value v, the actor's bid, the bid its critic values most (the CPT value of
the critic's predicted distribution, on a grid of 0.25), the exact best response of
``cptmarl.theory``, and the critic's and the exact CPT values at the actor's bid and at the best
response. An actor far from its critic's argmax is an optimisation failure (a flat critic, a
saturated actor); a critic's argmax far from the best response is the critic's error.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from cptmarl.reproduction.stats import load_run
from cptmarl.reproduction.theory_checks import agent_params
from cptmarl.theory import best_response, bid_cpt_value
from cptmarl.training.config import load_config
from cptmarl.training.io import load_checkpoint
from cptmarl.training.setup import build


def critic_values(learner, values: torch.Tensor, bids: torch.Tensor, v_max: float):
    """Bidder 0's actor bids ``[S, V]`` and its critic's objective ``[S, V, B]`` of each bid."""
    S, N, D, A = learner.S, learner.N, learner.D, learner.A
    obs = torch.zeros(S, N, len(values), D)
    obs[..., 0] = values / v_max
    with torch.no_grad():
        actor_bids = (learner._policy(learner.actor, obs)[:, 0, :, 0] + 1.0) * v_max / 2
        rows = obs.repeat_interleave(len(bids), dim=2)
        own = torch.zeros(S, N, rows.shape[2], A)
        own[:, 0, :, 0] = (bids * 2.0 / v_max - 1.0).repeat(len(values))
        z, logits = learner._dist(learner.critic, rows, own, own)
        is_cpt = learner._learners(learner.profiles.is_cpt)
        value = learner._value(z, logits, learner._learner_params(), is_cpt, None, None)
    return actor_bids, value[:, 0].view(S, len(values), len(bids))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--values", type=float, nargs="+", default=[30, 50, 60, 70, 80, 90])
    args = parser.parse_args()
    config = load_config(args.run / "config.yaml")
    setup = build(config)
    learner = setup.learner
    learner.load_state_dict(load_checkpoint(args.run / "checkpoints" / "last.pt")["learner"])
    v_max = float(config.env_kwargs.get("v_max", 100.0))
    n = int(config.env_kwargs.get("n_bidders", 2))
    params = agent_params(load_run(args.run), setup.agent_names[0])
    values = torch.tensor(args.values)
    bids = torch.arange(0.0, v_max + 0.125, 0.25)
    actor_bids, critic = critic_values(learner, values, bids, v_max)
    br = best_response(values, params, n - 1, (n - 1) / n, v_max)
    exact = bid_cpt_value(values[:, None], bids[None, :], params, n - 1, (n - 1) / n, v_max)
    at = lambda b: (b / 0.25).round().long().clamp(0, len(bids) - 1)  # noqa: E731
    for s, seed in enumerate(config.seeds):
        print(f"seed {seed}")
        for k, v in enumerate(values.tolist()):
            i, j = at(actor_bids[s, k]), at(br.bid[k])
            print(
                f"  v {v:5.1f}  actor {actor_bids[s, k]:6.2f}  critic argmax "
                f"{bids[critic[s, k].argmax()]:6.2f}  best response {br.bid[k]:6.2f}  |  "
                f"critic at actor {critic[s, k, i]:6.2f}, at BR {critic[s, k, j]:6.2f}  |  "
                f"exact at actor {exact[k, i]:6.2f}, at BR {br.cpt_value[k]:6.2f}"
            )


if __name__ == "__main__":
    main()
