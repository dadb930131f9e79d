"""The learner: CPT pieces, variant reductions, schedules, stacking, resume, devices, errors."""

from __future__ import annotations

import csv
import math
import time

import pytest
import torch

from cptmarl.agents.adaptive import BOUNDS
from cptmarl.agents.risk import (
    AgentRisk,
    actor_scale,
    build_profiles,
    cpt_target,
    phi_cross,
    terminal_cpt_value,
)
from cptmarl.cli import main
from cptmarl.cpt import CPTParams, cpt_estimate
from cptmarl.errors import TrainingError, UserError
from cptmarl.training.config import load_config
from cptmarl.training.runner import Trainer, adaptive_due, train

TK92 = CPTParams(0.88, 0.88, 2.25, 0.61, 0.69)
TIMING = ("env_steps_per_s", "updates_per_s", "wall_s", "cpu_s")


def tiny(**kw):
    """A config that trains in well under a second."""
    base = dict(
        env="spread",
        env_kwargs={"max_steps": 8},
        iterations=2,
        num_envs=3,
        steps_per_iteration=8,
        updates_per_iteration=3,
        batch_size=16,
        hidden=[16, 16],
        seeds=[0],
    )
    base.update(kw)
    return load_config(base)


def run_rows(config, iterations=None):
    t = Trainer(config)
    for _ in range(iterations or config.iterations):
        t.run_iteration()
    return t.rows


def without_timing(rows):
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def profiles_for(risks, n_seeds=1, visibility=None):
    n = len(risks)
    vis = torch.ones(n, n) if visibility is None else visibility
    return build_profiles(risks, n_seeds, vis)


# ------------------------------------------------------------------------------------ Phi
def test_phi_is_zero_without_enough_terminal_rows():
    p = profiles_for([AgentRisk(TK92), AgentRisk(TK92)])
    returns = torch.randn(1, 10, 2) * 5
    none = torch.zeros(1, 10, dtype=torch.bool)
    one = none.clone()
    one[0, 3] = True
    for ends in (none, one):
        phi = terminal_cpt_value(returns, ends, p.params, p.is_cpt, min_terminal=2)
        assert torch.equal(phi, torch.zeros(1, 2))


def test_phi_is_cpt_value_of_the_terminal_rows_only():
    p = profiles_for([AgentRisk(TK92), AgentRisk(None)])
    torch.manual_seed(0)
    returns = torch.randn(1, 12, 2, dtype=torch.float32) * 5
    ends = torch.zeros(1, 12, dtype=torch.bool)
    ends[0, [1, 4, 5, 9]] = True
    phi = terminal_cpt_value(returns, ends, p.params, p.is_cpt, min_terminal=2)
    expected = cpt_estimate(returns[0, ends[0], 0].double(), TK92)
    assert phi[0, 0].item() == pytest.approx(expected.item(), rel=1e-5)
    assert phi[0, 1].item() == 0.0  # the neutral agent


def test_actor_scale_clips_and_counts():
    phi = torch.tensor([[0.5, 100.0, -1e6]])
    scale, clipped = actor_scale(phi, nu=1.0, exp_clip=10.0)
    assert torch.all(torch.isfinite(scale))
    assert scale[0, 0].item() == pytest.approx(math.exp(0.5))
    assert scale[0, 1].item() == pytest.approx(math.exp(10.0))
    assert scale[0, 2].item() == pytest.approx(math.exp(-10.0))
    assert int(clipped) == 2
    ones, none = actor_scale(phi, nu=0.0, exp_clip=10.0)
    assert torch.equal(ones, torch.ones_like(phi)) and int(none) == 0


# ------------------------------------------------------------------------------------ critic
def test_identity_profiles_reduce_observability_target_to_bellman():
    p = profiles_for([AgentRisk(None)] * 3)
    torch.manual_seed(1)
    r, q = torch.randn(1, 3, 64) * 3, torch.randn(1, 3, 64) * 10
    not_done = (torch.rand(1, 1, 64) > 0.2).float()
    y = cpt_target(r, q, not_done, 0.99, p)
    torch.testing.assert_close(y, r + 0.99 * not_done * q, rtol=1e-6, atol=1e-5)


def test_phi_cross_averages_visible_transforms_and_keeps_losses_negative():
    seeking = CPTParams(1.2, 1.0, 0.8, 0.69, 0.61)
    averse = CPTParams(0.5, 0.5, 3.0, 0.61, 0.69)
    risks = [AgentRisk(seeking, 0.9, 1.1), AgentRisk(averse, 0.7, 1.3)]
    p = profiles_for(risks)
    values = torch.tensor([[[4.0, -4.0], [9.0, -9.0]]])  # [S=1, N=2, B=2]
    out = phi_cross(values, p)

    def f(params, wp, wm, x):
        a, lam = params.alpha, params.lam
        return wp * x**a if x >= 0 else -wm * lam * (-x) ** a

    for i in range(2):
        for b in range(2):
            x = values[0, i, b].item()
            want = sum(f(r.params, r.w_plus_const, r.w_minus_const, x) for r in risks) / 2
            assert out[0, i, b].item() == pytest.approx(want, rel=1e-5)
    assert torch.all(out[..., 1] < 0)
    # Agent 0 sees only itself: its own transform.
    alone = phi_cross(values, profiles_for(risks, visibility=torch.eye(2)))
    assert alone[0, 0, 0].item() == pytest.approx(0.9 * 4.0**1.2, rel=1e-5)


# ------------------------------------------------------------------------------------ variants
def test_nu_zero_cpt_is_exactly_maddpg():
    short = {"max_steps": 2}  # many terminal rows, so that Phi is not 0
    a = run_rows(tiny(variant="maddpg", agents="tk92", env_kwargs=short))
    b = run_rows(tiny(variant="cpt", agents="tk92", nu=0.0, env_kwargs=short))
    keep = [k for k in a[0] if k.startswith(("reward/", "loss/", "env/", "return_std/"))]
    assert [[r[k] for k in keep] for r in a] == [[r[k] for k in keep] for r in b]
    assert any(r["phi/agent_0"] != 0 for r in b)  # Phi was computed, and had no effect


def test_observability_with_neutral_agents_matches_maddpg():
    a = run_rows(tiny(variant="maddpg"))
    b = run_rows(tiny(variant="observability"))
    for ra, rb in zip(a, b, strict=True):
        for k in ra:
            if k.startswith(("loss/critic", "reward/")):
                assert rb[k] == pytest.approx(ra[k], rel=1e-4, abs=1e-5), k


def test_cpt_variant_changes_learning():
    """What ``cpt`` guarantees: on batches that hold finished episodes with nonzero returns,
    every CPT agent's ``exp(nu Phi)`` differs from 1, so its actor update differs from
    ``maddpg``'s. Two-step episodes put about half of each 32-row batch at an episode's end (a
    batch with fewer than ``min_terminal`` such rows keeps ``Phi = 0``, which is why 8-step
    episodes and 16-row batches made this test depend on one random draw)."""
    kw = dict(agents="tk92", env_kwargs={"max_steps": 2}, steps_per_iteration=4, batch_size=32)
    kw.update(iterations=4)
    a = run_rows(tiny(variant="maddpg", **kw))
    b = run_rows(tiny(variant="cpt", **kw))
    # 3 envs x 4 steps a iteration: updates start in iteration 2, once 32 rows are stored
    assert [r["updates_per_s"] > 0 for r in b] == [False, False, True, True]
    for agent in ("agent_0", "agent_1", "agent_2"):
        for ra, rb in zip(a[2:], b[2:], strict=True):
            assert ra[f"scale/{agent}"] == 1.0 and ra[f"phi/{agent}"] == 0.0  # maddpg: neutral
            assert rb[f"phi/{agent}"] != 0.0 and rb[f"scale/{agent}"] != 1.0
            assert ra[f"loss/actor/{agent}"] != rb[f"loss/actor/{agent}"]


# ------------------------------------------------------------------------------------ adaptive
def test_adaptive_schedule_defaults():
    c = tiny(variant="dynamic", iterations=61)
    assert [i for i in range(61) if adaptive_due(c, i)] == [20, 30, 40, 50, 60]
    assert not any(adaptive_due(tiny(variant="observability", iterations=61), i) for i in range(61))


def test_adaptive_parameters_move_only_on_schedule_and_stay_valid():
    c = tiny(
        variant="dynamic",
        agents="tk92",
        iterations=7,
        adaptive={"freeze_iterations": 2, "update_every": 3, "lr": 200.0},
    )
    rows = run_rows(c)
    alphas = [r["cpt/agent_0/lam"] for r in rows]
    changed = [i for i in range(1, len(alphas)) if alphas[i] != alphas[i - 1]]
    # Row i holds the parameters after iteration i; updates happen in iterations 2 and 5.
    assert set(changed) <= {2, 5} and 2 in changed
    assert alphas[0] == alphas[1] == pytest.approx(2.25)
    for r in rows:
        for name in ("alpha", "lam", "gamma", "delta"):
            lo, hi = BOUNDS[name]
            assert lo < r[f"cpt/agent_0/{name}"] < hi
        CPTParams(*(r[f"cpt/agent_0/{k}"] for k in ("alpha", "beta", "lam", "gamma", "delta")))


# ------------------------------------------------------------------------------------ stacking
def test_stacked_seeds_are_independent():
    """Seed 0 learns the same whether seed 1 or seed 2 is stacked beside it."""
    a = run_rows(tiny(seeds=[0, 1]))
    b = run_rows(tiny(seeds=[0, 2]))
    a0 = [r for r in a if r["seed"] == 0]
    b0 = [r for r in b if r["seed"] == 0]
    for ra, rb in zip(a0, b0, strict=True):
        for k in ra:
            if k.startswith(("reward/", "loss/")):
                assert rb[k] == pytest.approx(ra[k], rel=1e-5, abs=1e-6), k
    s1 = [r["loss/critic/agent_0"] for r in a if r["seed"] == 1]
    assert s1 != [r["loss/critic/agent_0"] for r in a0]


def test_tag_agents_with_different_observation_sizes_train():
    rows = run_rows(tiny(env="tag", env_kwargs={"max_steps": 8}, variant="cpt", agents="tk92"))
    assert {"reward/predator_0", "reward/prey_0"} <= set(rows[0])


# ------------------------------------------------------------------------------------ runs
def read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def train_interrupted(config, out, monkeypatch, at_call: int) -> None:
    """Train into ``out`` until a Ctrl-C during the ``at_call``-th iteration of this call."""
    original, calls = Trainer.run_iteration, {"n": 0}

    def interrupted(self):
        calls["n"] += 1
        if calls["n"] == at_call:
            raise KeyboardInterrupt
        return original(self)

    monkeypatch.setattr(Trainer, "run_iteration", interrupted)
    with pytest.raises(KeyboardInterrupt, match="resume"):
        train(config, out, progress=False)
    monkeypatch.setattr(Trainer, "run_iteration", original)


def test_resume_reproduces_an_uninterrupted_run(tmp_path, monkeypatch):
    c = tiny(variant="cpt", agents="tk92", iterations=5, checkpoint_every=2, seeds=[0, 1])
    train(c, tmp_path / "full", progress=False)
    # Ctrl-C during the 4th iteration; last checkpoint after 2
    train_interrupted(c, tmp_path / "cut", monkeypatch, at_call=4)
    assert not (tmp_path / "cut" / "finished.json").exists()
    train(c, tmp_path / "cut", resume=True, progress=False)
    full, cut = read_csv(tmp_path / "full/metrics.csv"), read_csv(tmp_path / "cut/metrics.csv")
    assert without_timing(full) == without_timing(cut)
    assert (tmp_path / "cut" / "finished.json").exists()


def test_run_directory_is_not_overwritten(tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "something").write_text("keep")
    with pytest.raises(UserError, match="not empty"):
        train(tiny(), tmp_path / "x", progress=False)


def test_nan_stops_the_run_naming_the_quantity(monkeypatch):
    from cptmarl.training import seed_envs

    real = seed_envs.make_env

    def nan_env(*args, **kwargs):
        env = real(*args, **kwargs)
        step = env.step

        def bad_step(actions):
            obs, rew, term, trunc, info = step(actions)
            return obs, rew * float("nan"), term, trunc, info

        env.step = bad_step
        return env

    monkeypatch.setattr(seed_envs, "make_env", nan_env)
    with pytest.raises(TrainingError, match=r"reward/agent_0 became nan at iteration 0"):
        run_rows(tiny())


def test_cli_train_and_evaluate_auction(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(
        [
            "train",
            "--env",
            "auction",
            "--variant",
            "cpt",
            "--iterations",
            "2",
            "--num-envs",
            "8",
            "--batch-size",
            "8",
            "--updates",
            "2",
            "--seeds",
            "0",
            "1",
            "--set",
            "steps_per_iteration=2",
            "--set",
            "hidden=[8]",
            "--agents",
            "tk92",
            "--quiet",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    rows = read_csv(out / "metrics.csv")
    assert len(rows) == 4 and {r["seed"] for r in rows} == {"0", "1"}
    for r in rows:
        for k, v in r.items():
            if k not in ("iteration", "seed"):
                assert math.isfinite(float(v)), k
    assert main(["evaluate", str(out), "--episodes", "3"]) == 0
    bids = read_csv(out / "eval" / "bids.csv")
    assert len(bids) == 2 * 6 * 101
    assert all(0.0 <= float(b["bid"]) <= 100.0 for b in bids)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--env", "auction", "--iterations", "-1"], "iterations must be an integer >= 0"),
        (["--config", "/does/not/exist.yaml"], "does not exist"),
        (["--set", "variant=fancy"], "unknown variant 'fancy'"),
        (["--set", "agents={alpha: 1, beta: 1, lam: -2, gamma: 0.6, delta: 0.6}"], "lam"),
        (["--set", "bogus=1"], "unknown config key 'bogus'"),
    ],
)
def test_cli_bad_input_is_one_line(tmp_path, capsys, argv, message):
    assert main(["train", *argv, "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_cli_malformed_config_file(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("env: [unclosed\n")
    assert main(["train", "--config", str(bad), "--out", str(tmp_path / "r")]) == 2
    assert "not valid YAML" in capsys.readouterr().err


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_trains_on_cuda():
    rows = run_rows(
        tiny(
            device="cuda",
            variant="dynamic",
            agents="tk92",
            adaptive={"freeze_iterations": 0, "update_every": 1},
        )
    )
    assert all(math.isfinite(r["loss/critic/agent_0"]) for r in rows)


def test_cuda_request_without_cuda_is_a_clear_error():
    if torch.cuda.is_available():
        pytest.skip("CUDA is present")
    with pytest.raises(UserError, match="CUDA is not available"):
        Trainer(tiny(device="cuda"))


def test_tensorboard_events_are_written(tmp_path):
    pytest.importorskip("tensorboard")
    train(tiny(tensorboard=True), tmp_path / "tb", progress=False)
    assert list((tmp_path / "tb" / "tensorboard").glob("events.out.tfevents.*"))


def test_gradient_clipping_is_per_network():
    from cptmarl.agents.networks import StackedMLP, groupwise_clip_

    net = StackedMLP(3, 4, [8], 2, generators=[torch.Generator().manual_seed(0)])
    x = torch.randn(3, 16, 4)
    scale = torch.tensor([1.0, 100.0, 1e-4]).view(3, 1, 1)  # one network's loss is tiny
    (net(x) * scale).sum().backward()
    before = torch.stack([p.grad.flatten(1).norm(dim=1) ** 2 for p in net.parameters()]).sum(0)
    norms = groupwise_clip_([p.grad for p in net.parameters()], max_norm=1.0)
    torch.testing.assert_close(norms, before.sqrt())
    after = torch.stack([p.grad.flatten(1).norm(dim=1) ** 2 for p in net.parameters()]).sum(0)
    assert torch.all(after.sqrt() <= 1.0 + 1e-5)
    assert after[2].sqrt() == pytest.approx(norms[2].item(), rel=1e-5)  # below the bound: kept


def test_grad_clip_config_trains():
    rows = run_rows(tiny(grad_clip=0.5, variant="cpt", agents="tk92"))
    assert all(math.isfinite(r["loss/actor/agent_0"]) for r in rows)


def test_resuming_a_finished_run(tmp_path):
    c = tiny()
    train(c, tmp_path / "r", progress=False)
    before = (tmp_path / "r" / "metrics.csv").read_text()
    assert train(c, tmp_path / "r", resume=True, progress=False) == tmp_path / "r"
    assert (tmp_path / "r" / "metrics.csv").read_text() == before  # nothing retrained
    with pytest.raises(UserError, match="finished run with other settings"):
        train(tiny(iterations=3), tmp_path / "r", resume=True, progress=False)


@pytest.mark.parametrize("variant", ["maddpg", "distributional"])
def test_preact_limit_brings_a_saturated_actor_back(variant):
    """An actor whose tanh is saturated (pre-activation 8, gradient ~1e-7) stays there without
    the penalty, and comes back towards the limit with it."""

    def final_pre(limit):
        config = tiny(variant=variant, preact_limit=limit, updates_per_iteration=20, lr_actor=1e-2)
        t = Trainer(config)
        learner = t.setup.learner
        with torch.no_grad():
            learner.actor.biases[-1].fill_(8.0)
        for _ in range(t.config.iterations):
            t.run_iteration()
        obs = torch.zeros(learner.G, 4, learner.D)
        return learner.actor.pre_activation(obs).mean().item()

    assert final_pre(None) > 7.9  # measured 7.98 (maddpg)
    assert final_pre(2.0) < 6.5  # measured 5.49 (maddpg)


def test_preact_limit_penalty_is_zero_inside_the_limit():
    t = Trainer(tiny(preact_limit=2.0))
    pre = torch.tensor([-1.9, 0.0, 1.99, 2.5, -3.0]).view(1, 5, 1).expand(t.setup.learner.G, 5, 1)
    got = t.setup.learner._saturation(pre)
    torch.testing.assert_close(got, torch.full_like(got, (0.25 + 1.0) / 5))


# ------------------------------------------------------------------------ actor averaging
def test_average_actor_is_the_uniform_mean_of_the_averaged_iterations():
    c = tiny(iterations=4, average_actor_from=0.5, seeds=[0, 1])
    t = Trainer(c)
    seen = []
    for it in range(4):
        t.run_iteration()
        if it >= 2:  # floor(0.5 * 4) = 2: iterations 2 and 3 join the average
            seen.append([p.detach().clone() for p in t.setup.learner.actor.tensors()])
    learner = t.setup.learner
    assert learner.n_averaged == 2
    for k, p in enumerate(learner.average_actor.tensors()):
        torch.testing.assert_close(p, (seen[0][k] + seen[1][k]) / 2, rtol=1e-6, atol=1e-7)
    assert not torch.equal(seen[0][0], seen[1][0])  # the average is not one of its terms


def test_the_saved_policy_is_the_average(tmp_path):
    from cptmarl.training.io import latest_policy, load_checkpoint

    c = tiny(iterations=4, average_actor_from=0.25, checkpoint_every=2)
    train(c, tmp_path / "run", progress=False)
    policy = load_checkpoint(latest_policy(tmp_path / "run"), "cpu")
    assert policy["averaged_iterations"] == 3
    state = load_checkpoint(tmp_path / "run/checkpoints/last.pt", "cpu")
    average = state["learner"]["average_actor"]
    assert all(torch.equal(policy["actor"][k], average[k]) for k in average)
    assert not torch.equal(policy["actor"]["weights.0"], state["learner"]["actor"]["weights.0"])


@pytest.mark.parametrize("of", ["weights", "actions"])
def test_resume_keeps_the_average_exact(tmp_path, monkeypatch, of):
    c = tiny(iterations=5, average_actor_from=0.2, checkpoint_every=2, average_actor_of=of)
    train(c, tmp_path / "full", progress=False)
    train_interrupted(c, tmp_path / "cut", monkeypatch, at_call=4)
    train(c, tmp_path / "cut", resume=True, progress=False)
    from cptmarl.training.io import latest_policy, load_checkpoint

    a = load_checkpoint(latest_policy(tmp_path / "full"), "cpu")["actor"]
    b = load_checkpoint(latest_policy(tmp_path / "cut"), "cpu")["actor"]
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_the_saved_policy_is_fitted_to_the_recorded_actions(tmp_path):
    from cptmarl.agents.policy_average import fit_action_average
    from cptmarl.training.io import latest_policy, load_checkpoint

    c = tiny(iterations=4, average_actor_from=0.5, average_actor_of="actions", seeds=[0, 1])
    train(c, tmp_path / "run", progress=False)
    policy = load_checkpoint(latest_policy(tmp_path / "run"), "cpu")
    t = Trainer(c)
    t.load_state_dict(load_checkpoint(tmp_path / "run/checkpoints/last.pt", "cpu"))
    learner = t.setup.learner
    obs, actions = learner.action_record.tensors()
    # 2 averaged iterations x 24 rows (3 envs x 8 steps), per actor group (2 seeds x 3 agents)
    assert obs.shape == (6, 48, learner.D) and actions.shape == (6, 48, learner.A)
    refit = fit_action_average(learner.average_actor, obs, actions)
    assert all(torch.equal(policy["actor"][k], v) for k, v in refit.state_dict().items())
    weights = load_checkpoint(tmp_path / "run/checkpoints/last.pt", "cpu")["learner"]
    assert not torch.equal(policy["actor"]["weights.0"], weights["average_actor"]["weights.0"])


def test_the_action_record_is_bounded(monkeypatch):
    import cptmarl.training.trainer as trainer_module

    monkeypatch.setattr(trainer_module, "RECORD_ROWS", 30)  # 3 averaged iterations: 10 rows each
    t = Trainer(tiny(iterations=6, average_actor_from=0.5, average_actor_of="actions"))
    for _ in range(6):
        t.run_iteration()
    obs, _ = t.setup.learner.action_record.tensors()
    assert obs.shape[1] == 30


@pytest.mark.parametrize("value", ["outputs", None, 1])
def test_average_actor_of_must_be_named(value):
    with pytest.raises(UserError, match="average_actor_of must be one of weights, actions"):
        tiny(average_actor_of=value, average_actor_from=0.5)


def test_an_action_average_needs_its_start():
    with pytest.raises(UserError, match="average_actor_of: actions needs average_actor_from"):
        tiny(average_actor_of="actions")


@pytest.mark.parametrize("value", [1.0, -0.1, "half", True])
def test_average_actor_from_must_be_a_fraction(value):
    with pytest.raises(UserError, match="average_actor_from must be null"):
        tiny(average_actor_from=value)


def test_iterations_flush_denormals_and_leave_the_mode_as_they_found_it():
    """An iteration on the CPU flushes denormals (Adam's decaying moments are slow as
    denormals) and turns the mode off after it, also when the iteration raises."""
    denormal = torch.tensor(1e-40, dtype=torch.float32)
    seen = []
    trainer = Trainer(tiny())
    inner = trainer._run_iteration

    def probe():
        seen.append(float(denormal * 1.0))
        return inner()

    trainer._run_iteration = probe
    trainer.run_iteration()
    assert seen == [0.0]
    assert float(denormal * 1.0) > 0.0

    def fail():
        raise RuntimeError("boom")

    trainer._run_iteration = fail
    with pytest.raises(RuntimeError):
        trainer.run_iteration()
    assert float(denormal * 1.0) > 0.0


def test_cpu_s_counts_the_iterations_cpu_time_not_its_waits():
    """``cpu_s`` is the CPU time the iteration's process spent, which on a VM leaves out what
    the host took; ``wall_s`` is its wall time. An iteration that sleeps 0.3 s beside 0.2 s of
    work has a wall time of at least 0.5 s and a CPU time of at least 0.2 s but well under
    0.5 s."""
    trainer = Trainer(tiny())
    inner = trainer._updates

    def work_and_wait(it):
        start = time.process_time()
        while time.process_time() - start < 0.2:
            pass
        time.sleep(0.3)
        return inner(it)

    trainer._updates = work_and_wait
    row = trainer.run_iteration()[0]
    assert row["wall_s"] >= 0.5
    assert 0.2 <= row["cpu_s"] < 0.45


def test_own_action_mlp_is_the_mlp_at_the_changed_input():
    """own_action_mlp: the first layer split into the base input's product plus the change
    times its rows; values and gradients as on the changed input, repeats included."""
    from cptmarl.agents.networks import StackedMLP, own_action_mlp, stacked_mlp

    torch.manual_seed(0)
    G, B, W, A, K = 4, 5, 13, 2, 3
    rows = torch.tensor([[9, 10], [11, 12], [9, 10], [11, 11]])  # the last: a padded entry
    for hidden in ((16, 16), ()):
        net = StackedMLP(G, W, hidden, 2).double()
        base = torch.randn(G, B, W, dtype=torch.float64)
        change = torch.randn(G, B * K, A, dtype=torch.float64, requires_grad=True)
        keep = torch.ones(A, dtype=torch.float64)
        keep[1] = 0.0  # network 3's padded entry: its change is 0, as the learner masks it
        change_used = torch.where(torch.arange(G).view(G, 1, 1) == 3, change * keep, change)
        changed = base.repeat_interleave(K, dim=1).clone()
        for g in range(G):
            for j in range(A):
                changed[g, :, rows[g, j]] += change_used[g, :, j]
        ref = stacked_mlp(list(net.weights), list(net.biases), changed)
        got = own_action_mlp(net.weights, net.biases, base, rows, change_used, repeats=K)
        torch.testing.assert_close(got, ref, rtol=0, atol=1e-12)
        wanted = [change, *net.parameters()]
        for a, b in zip(
            torch.autograd.grad(got.square().sum(), wanted, retain_graph=True),
            torch.autograd.grad(ref.square().sum(), wanted),
            strict=True,
        ):
            torch.testing.assert_close(a, b, rtol=0, atol=1e-10)
