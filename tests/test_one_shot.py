"""One-shot envs (every step terminates its episode): critic targets without target networks.

The learner skips the next-state values that a terminated row multiplies by 0. For the
scalar critics the update is then bit for bit the bootstrapping one; for the distributional
critics the target is one atom of mass 1 instead of M copies of the reward with the target
critic's probabilities, the same distribution, equal to float rounding.
"""

from __future__ import annotations

import copy
import dataclasses

import pytest
import torch

from cptmarl.envs.auction import FirstPriceAuctionEnv
from cptmarl.envs.base import is_one_shot
from cptmarl.errors import TrainingError
from cptmarl.training.config import load_config
from cptmarl.training.runner import Trainer


def _auction(**kw):
    base = dict(
        env="auction",
        env_kwargs={"n_bidders": 2},
        agents="tk92",
        iterations=2,
        num_envs=16,
        steps_per_iteration=4,
        updates_per_iteration=2,
        batch_size=32,
        hidden=[16, 16],
        seeds=[0, 1],
        compile=False,
    )
    base.update(kw)
    return load_config(base)


def _both_updates(config):
    """The same update from the same state on the same batch, without and with bootstrapping."""
    trainer = Trainer(config)
    trainer.run_iteration()
    one_shot = trainer.setup.learner
    assert one_shot.spec.bootstrap is False
    bootstrapping = copy.deepcopy(one_shot)
    bootstrapping.spec = dataclasses.replace(one_shot.spec, bootstrap=True)
    batch = trainer.buffer.sample(config.batch_size, trainer.replay_gens)
    assert bool(batch.terminated.all())
    out = [learner.update(batch) for learner in (one_shot, bootstrapping)]
    nets = [
        [t for net in (lr.actor, lr.critic) for t in net.state_dict().values()]
        for lr in (one_shot, bootstrapping)
    ]
    return out, nets


def test_the_games_that_are_one_shot_say_so():
    assert is_one_shot(FirstPriceAuctionEnv(num_envs=2))
    assert not is_one_shot(object())  # no attribute: not one-shot


@pytest.mark.parametrize("variant", ["maddpg", "cpt", "observability", "dynamic"])
def test_scalar_critics_update_bit_for_bit_as_when_bootstrapping(variant):
    (a, b), (wa, wb) = _both_updates(_auction(variant=variant))
    for key in ("critic_loss", "actor_loss"):
        assert torch.equal(a[key], b[key]), key
    assert all(torch.equal(x, y) for x, y in zip(wa, wb, strict=True))


@pytest.mark.parametrize(
    "settings",
    [
        {"distribution": "mixture", "mixture_loss": "crps"},
        {"distribution": "mixture", "mixture_loss": "unit_mass"},
        {"distribution": "quantile", "n_quantiles": 16},
    ],
    ids=["mixture-crps", "mixture-unit-mass", "quantile"],
)
def test_distributional_critics_update_as_when_bootstrapping(settings):
    config = _auction(variant="distributional", critic_input="own", **settings)
    (a, b), (wa, wb) = _both_updates(config)
    for key in ("critic_loss", "actor_loss"):
        torch.testing.assert_close(a[key], b[key], rtol=1e-5, atol=1e-6)
    for x, y in zip(wa, wb, strict=True):
        torch.testing.assert_close(x, y, rtol=1e-5, atol=1e-6)


def test_a_one_shot_env_that_does_not_terminate_is_a_one_line_error(monkeypatch):
    step = FirstPriceAuctionEnv.step

    def step_without_terminating(self, actions):
        obs, rewards, terminated, truncated, info = step(self, actions)
        return obs, rewards, torch.zeros_like(terminated), torch.ones_like(truncated), info

    monkeypatch.setattr(FirstPriceAuctionEnv, "step", step_without_terminating)
    with pytest.raises(TrainingError, match="declares one_shot = True") as err:
        Trainer(_auction()).run_iteration()
    assert "\n" not in str(err.value)
