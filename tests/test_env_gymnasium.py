"""Single-agent Gymnasium envs as N = 1: `gymnasium:ID`, the adapter, and cptmarl/Lottery-v0."""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest
import torch

gymnasium = pytest.importorskip("gymnasium")
from gymnasium import spaces  # noqa: E402

from cptmarl.cli import main  # noqa: E402
from cptmarl.cpt import CPTParams  # noqa: E402
from cptmarl.envs import make_env  # noqa: E402
from cptmarl.envs.base import MultiAgentEnv  # noqa: E402
from cptmarl.envs.gymnasium_adapter import GymnasiumVectorEnv  # noqa: E402
from cptmarl.envs.gymnasium_lottery import LOTTERY_ID, LotteryGymEnv  # noqa: E402
from cptmarl.envs.lottery import (  # noqa: E402
    LOTTERY_CASES,
    cpt_optimal_exposure,
    ev_optimal_exposure,
)
from cptmarl.errors import UserError  # noqa: E402
from cptmarl.training.config import load_config  # noqa: E402

PENDULUM = "gymnasium:Pendulum-v1"


class Counter(gymnasium.Env):
    """Observes the step count ``[t]``; terminates at ``end``; records the actions it gets."""

    def __init__(self, end=3, action_space=None, observation_space=None):
        self.end = end
        self.action_space = action_space or spaces.Box(
            np.array([-3.0, 0.0], np.float32), np.array([5.0, 2.0], np.float32)
        )
        self.observation_space = observation_space or spaces.Box(0, 100, (1,), np.float32)
        self.actions: list[np.ndarray] = []
        self.t = 0

    def _obs(self):
        if isinstance(self.observation_space, spaces.Discrete):
            return self.t
        return np.array([self.t], np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        self.actions.append(np.array(action))
        self.t += 1
        return self._obs(), float(self.t), self.t >= self.end, False, {}


def _counters(**kw):
    made: list[Counter] = []

    def env_fn():
        made.append(Counter(**kw))
        return made[-1]

    return made, env_fn


# --------------------------------------------------------------------------- the interface
def test_pendulum_has_the_batched_interface():
    env = make_env(PENDULUM, 3, "cpu", 0)
    assert isinstance(env, MultiAgentEnv)
    assert (env.n_agents, env.agent_names, env.obs_dims, env.action_dims) == (
        1,
        ["agent_0"],
        [3],
        [1],
    )
    assert env.max_steps == 200 and env.num_envs == 3 and env.device == torch.device("cpu")
    (obs,) = env.reset(seed=1)
    assert obs.shape == (3, 3) and obs.dtype == torch.float32
    nxt, rewards, term, trunc, info = env.step([torch.zeros(3, 1)])
    assert nxt[0].shape == (3, 3) and rewards.shape == (3, 1) and rewards.dtype == torch.float32
    assert term.shape == trunc.shape == (3,) and term.dtype == torch.bool
    assert info["final_obs"] is nxt and info["metrics"] == {}
    assert bool((rewards <= 0).all())  # Pendulum's cost is never negative


def test_actions_in_minus_one_one_map_onto_the_box():
    made, env_fn = _counters()
    env = GymnasiumVectorEnv(env_fn, 2, seed=0, max_steps=10)
    env.reset()
    env.step([torch.tensor([[-1.0, 1.0], [0.0, 7.0]])])
    assert np.allclose(made[0].actions[0], [-3.0, 2.0])  # -1 -> low, 1 -> high
    assert np.allclose(made[1].actions[0], [1.0, 2.0])  # 0 -> the middle; 7 clipped to 1
    assert made[0].actions[0].dtype == np.float32
    with pytest.raises(ValueError, match="contains NaN"):
        env.step([torch.full((2, 2), math.nan)])


def test_same_step_auto_reset_with_final_obs_and_termination():
    _, env_fn = _counters(end=3)
    env = GymnasiumVectorEnv(env_fn, 2, seed=0, max_steps=10)
    env.reset()
    for t in (1, 2):
        obs, _, term, trunc, info = env.step([torch.zeros(2, 2)])
        assert obs[0][:, 0].tolist() == [t, t] and info["final_obs"] is obs
        assert not term.any() and not trunc.any()
    obs, rewards, term, trunc, info = env.step([torch.zeros(2, 2)])
    assert term.tolist() == [True, True] and trunc.tolist() == [False, False]
    assert info["final_obs"][0][:, 0].tolist() == [3, 3]  # the true last observation
    assert obs[0][:, 0].tolist() == [0, 0]  # already the next episode's first one
    assert rewards[:, 0].tolist() == [3.0, 3.0]
    obs, *_ = env.step([torch.zeros(2, 2)])
    assert obs[0][:, 0].tolist() == [1, 1]  # no step lost to the reset (NEXT_STEP would)


def test_time_limit_truncates_and_a_terminal_step_at_the_limit_is_terminated():
    _, env_fn = _counters(end=100)
    env = GymnasiumVectorEnv(env_fn, 1, seed=0, max_steps=2)
    assert env.max_steps == 2
    env.reset()
    env.step([torch.zeros(1, 2)])
    obs, _, term, trunc, info = env.step([torch.zeros(1, 2)])
    assert (term.item(), trunc.item()) == (False, True)
    assert info["final_obs"][0].item() == 2 and obs[0].item() == 0
    _, env_fn = _counters(end=2)
    env = GymnasiumVectorEnv(env_fn, 1, seed=0, max_steps=2)
    env.reset()
    env.step([torch.zeros(1, 2)])
    _, _, term, trunc, _ = env.step([torch.zeros(1, 2)])
    assert (term.item(), trunc.item()) == (True, False)


def test_discrete_observations_are_one_hot():
    _, env_fn = _counters(end=2, observation_space=spaces.Discrete(4))
    env = GymnasiumVectorEnv(env_fn, 2, seed=0, max_steps=5)
    assert env.obs_dims == [4]
    assert env.reset()[0].tolist() == [[1, 0, 0, 0]] * 2
    obs, *_ = env.step([torch.zeros(2, 2)])
    assert obs[0].tolist() == [[0, 1, 0, 0]] * 2


def _roll(env, steps, seed):
    gen = torch.Generator().manual_seed(0)
    out = [env.reset(seed=seed)[0]]
    for _ in range(steps):
        obs, rew, term, trunc, info = env.step([torch.rand(env.num_envs, 1, generator=gen) * 2 - 1])
        out += [obs[0], rew, term, trunc, info["final_obs"][0]]
    return out


def test_seeding_is_reproducible_across_auto_resets():
    a = _roll(make_env(PENDULUM, 2, "cpu", None, max_steps=4), 10, seed=5)
    b = _roll(make_env(PENDULUM, 2, "cpu", None, max_steps=4), 10, seed=5)
    c = _roll(make_env(PENDULUM, 2, "cpu", None, max_steps=4), 10, seed=6)
    assert all(torch.equal(x, y) for x, y in zip(a, b, strict=True))
    assert not torch.equal(a[0], c[0])
    assert not torch.equal(a[0][0], a[0][1])  # the copies get different derived seeds
    assert any(bool(x.any()) for x in a[4::5])  # episodes of 4 steps were truncated in there
    # the constructor's seed is the first reset's: same seed, same start
    d = make_env(PENDULUM, 2, "cpu", 5, max_steps=4).reset()
    assert torch.equal(d[0], a[0])


# --------------------------------------------------------------------------- one-line errors
@pytest.mark.parametrize(
    ("name", "kwargs", "needle"),
    [
        ("gymnasium:CartPole-v1", {}, "has a Discrete action space (Discrete(2))"),
        ("gymnasium:Nope-v0", {}, "gymnasium.make('Nope-v0') failed: NameNotFound"),
        (PENDULUM, {"g_": 1}, "unexpected keyword argument 'g_'"),
        (PENDULUM, {"max_steps": 0}, "max_steps must be an integer >= 1, got 0"),
        ("gymnasium:no_such_mod:X-v0", {}, "no module named 'no_such_mod'"),
        (f"gymnasium:{LOTTERY_ID}", {"case": "big"}, "unknown lottery case 'big'"),
    ],
)
def test_bad_gymnasium_envs_are_one_line_errors(name, kwargs, needle):
    with pytest.raises(UserError) as exc:
        make_env(name, 2, "cpu", 0, **kwargs)
    assert needle in str(exc.value) and "\n" not in str(exc.value)
    assert str(exc.value).startswith(f"env {name!r}")


@pytest.mark.parametrize(
    ("action_space", "needle"),
    [
        (spaces.MultiDiscrete([2, 3]), "MultiDiscrete action space"),
        (spaces.Box(-np.inf, np.inf, (2,)), "unbounded Box action space"),
    ],
)
def test_other_action_spaces_are_refused(action_space, needle):
    _, env_fn = _counters(action_space=action_space)
    with pytest.raises(UserError, match=needle):
        GymnasiumVectorEnv(env_fn, 1, max_steps=5)


def test_an_env_without_time_limit_needs_max_steps():
    _, env_fn = _counters()
    with pytest.raises(UserError, match="no episode limit.*env_kwargs.max_steps"):
        GymnasiumVectorEnv(env_fn, 1)


@pytest.mark.parametrize("name", ["gymnasium:", "gymnasium:a:b:c", "gymnasium:bad mod:X-v0"])
def test_malformed_names_fail_in_the_config(name):
    with pytest.raises(UserError, match="is not a Gymnasium id"):
        load_config({"env": name})


def test_missing_gymnasium_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "gymnasium", None)  # `import gymnasium` raises ImportError
    with pytest.raises(UserError) as exc:
        make_env(PENDULUM, 1, "cpu", 0)
    assert "needs gymnasium" in str(exc.value) and "pip install 'cptmarl[gymnasium]'" in str(
        exc.value
    )


# --------------------------------------------------------------------------- training
TINY = ["--num-envs", "2", "--batch-size", "8", "--updates", "2", "--quiet"]


def test_pendulum_trains_one_iteration_and_evaluates(tmp_path, capsys):
    run = tmp_path / "pendulum"
    assert main(["train", "--env", PENDULUM, "--iterations", "1", "--out", str(run)]) == 0
    assert (run / "finished.json").is_file()
    assert main(["evaluate", str(run), "--episodes", "2"]) == 0
    summary = json.loads((run / "eval" / "summary.json").read_text())
    ret = summary["seeds"]["0"]["return"]["agent_0"]
    assert -200 * (math.pi**2 + 0.1 * 64 + 0.001 * 4) <= ret <= 0  # Pendulum's cost bounds
    capsys.readouterr()


@pytest.mark.parametrize(
    "variant",
    [
        ["--variant", "maddpg"],
        ["--variant", "cpt", "--agents", "tk92"],
        ["--variant", "distributional", "--agents", "tk92"],
        ["--variant", "distributional", "--agents", "tk92", "--set", "distribution=mixture"],
        ["--variant", "observability", "--agents", "tk92"],
        ["--variant", "dynamic", "--agents", "tk92"],
    ],
    ids=["ddpg", "cpt", "distributional", "mixture", "observability", "dynamic"],
)
def test_every_variant_trains_with_one_agent(tmp_path, variant):
    argv = ["train", "--env", PENDULUM, *variant, "--iterations", "2", *TINY]
    argv += ["--set", "steps_per_iteration=6", "--set", "env_kwargs.max_steps=3"]
    assert main([*argv, "--out", str(tmp_path / "run")]) == 0
    rows = (tmp_path / "run" / "metrics.csv").read_text().splitlines()
    assert len(rows) == 3 and "reward/agent_0" in rows[0]


# --------------------------------------------------------------------------- our risky task
def test_lottery_gymnasium_env_rules():
    env = gymnasium.make(LOTTERY_ID, case="gain_low")
    assert env.spec.max_episode_steps == 1
    case = LOTTERY_CASES["gain_low"]
    obs, _ = env.reset(seed=0)
    wins, n = 0, 4000
    for _ in range(n):
        _, reward, term, trunc, info = env.step(np.array([0.25], np.float32))
        assert term and info["exposure"] == 0.25  # (trunc too: the TimeLimit of 1 step)
        assert reward == pytest.approx(0.25 * info["risky_outcome"] + 0.75 * case.sure)
        wins += info["risky_outcome"] == case.x_win
        env.reset()
    assert abs(wins / n - case.p) < 4 * math.sqrt(case.p * (1 - case.p) / n)
    assert isinstance(env.unwrapped, LotteryGymEnv) and obs.tolist() == [1.0]


def test_module_form_imports_the_registering_module():
    env = make_env(f"gymnasium:cptmarl.envs.gymnasium_lottery:{LOTTERY_ID}", 4, "cpu", 0)
    assert (env.max_steps, env.obs_dims, env.action_dims) == (1, [1], [1])
    env.reset()
    _, rewards, term, _, info = env.step([torch.full((4, 1), -1.0)])  # exposure 0: the sure 0
    assert rewards.abs().sum() == 0 and bool(term.all())
    assert torch.equal(info["final_obs"][0], torch.ones(4, 1))


def _learned_exposures(run_dir, config) -> list[float]:
    from cptmarl.training.io import latest_policy, load_checkpoint
    from cptmarl.training.runner import build

    setup = build(config)
    setup.learner.actor.load_state_dict(load_checkpoint(latest_policy(run_dir), "cpu")["actor"])
    obs = torch.ones(len(config.seeds), 1, 1, setup.learner.D)
    return ((setup.learner.act(obs, 0.0)[:, 0, 0, 0] + 1) / 2).tolist()  # [0, 1] Box


#: The theory-fourfold preset's learner before its quantile critic (the mixture these exposures
#: were measured with), on one case, at a budget of seconds.
LOTTERY_RUN = {
    "env": f"gymnasium:{LOTTERY_ID}",
    "env_kwargs": {"case": "mixed"},
    "critic_input": "own",
    "distribution": "mixture",
    "n_atoms": 8,
    "mixture_loss": "unit_mass",
    "preact_limit": 2.0,
    "num_envs": 64,
    "steps_per_iteration": 4,
    "batch_size": 256,
    "buffer_size": 20000,
    "hidden": [32, 32],
    "lr_critic": 3.0e-3,
    "sigma_start": 1.0,
    "sigma_end": 0.5,
    "seeds": [0, 1, 2],
    "checkpoint_every": 1000,
}


@pytest.mark.parametrize(
    ("agents", "settings"),
    [
        # seeds 0-9 at this budget: exposures 0.008-0.016 (CPT optimum 0, EV optimum 1)
        (
            "tk92",
            {"variant": "distributional", "iterations": 12, "updates_per_iteration": 25}
            | {"lr_actor": 3e-3, "actor_warmup": 2},
        ),
        # seeds 0-9 at this budget: exposures 0.95-0.987 (EV optimum 1); 7-16 s on 2 cores
        pytest.param(
            "neutral",
            {"variant": "maddpg", "iterations": 30, "updates_per_iteration": 50}
            | {"lr_actor": 1e-3, "actor_warmup": 5},
            marks=pytest.mark.slow,
        ),
    ],
    ids=["cpt", "neutral"],
)
def test_a_single_agent_learns_the_optimal_bet(tmp_path, agents, settings):
    import cptmarl

    cpt, ev = cpt_optimal_exposure("mixed", CPTParams.tk92()), ev_optimal_exposure("mixed")
    assert (cpt, ev) == (0.0, 1.0)  # loss aversion rejects the +110/-100 coin; EV takes it
    config = load_config({**LOTTERY_RUN, **settings, "agents": agents})
    cptmarl.train(config, tmp_path / "run", progress=False)
    optimum = ev if agents == "neutral" else cpt
    learned = _learned_exposures(tmp_path / "run", config)
    assert all(abs(x - optimum) < 0.1 for x in learned), (optimum, learned)
