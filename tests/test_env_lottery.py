"""The risky-choice lottery env: rules, exact optima, the EV/CPT gap, PettingZoo version."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from cptmarl.cpt import CPTParams
from cptmarl.envs import make_env
from cptmarl.envs.lottery import (
    LOTTERY_CASES,
    LotteryCase,
    action_to_exposure,
    case_lottery,
    cpt_optimal_exposure,
    ev_optimal_exposure,
    exposure_cpt_value,
    exposure_to_action,
)
from cptmarl.errors import UserError

torch.set_num_threads(1)
TK92 = CPTParams.tk92()


# ----------------------------------------------------------- independent CPT of R(theta), numpy
def tk_w(p, g):
    return 0.0 if p <= 0 else 1.0 if p >= 1 else p**g / (p**g + (1 - p) ** g) ** (1 / g)


def u(x):
    return x**0.88 if x >= 0 else -2.25 * (-x) ** 0.88


def cpt_two(a, pa, b):
    """TK92 CPT of {a: pa, b: 1 - pa} from the definition (rank-dependent, ref 0)."""
    (hi, ph), (lo, pl) = sorted([(a, pa), (b, 1 - pa)], reverse=True)
    if lo >= 0:
        return tk_w(ph, 0.61) * u(hi) + (1 - tk_w(ph, 0.61)) * u(lo)
    if hi < 0:
        return (1 - tk_w(pl, 0.69)) * u(hi) + tk_w(pl, 0.69) * u(lo)
    return tk_w(ph, 0.61) * u(hi) + tk_w(pl, 0.69) * u(lo)


def brute_force_tk92(c: LotteryCase, points=20_001):
    theta = np.linspace(0.0, 1.0, points)
    vals = np.array(
        [
            cpt_two(t * c.x_win + (1 - t) * c.sure, c.p, t * c.x_lose + (1 - t) * c.sure)
            for t in theta
        ]
    )
    k = int(np.argmax(vals))
    return theta[k], vals[k]


# ------------------------------------------------------------------------------------ optima
def test_five_cases_cover_the_fourfold_pattern_and_a_mixed_gamble():
    cases = list(LOTTERY_CASES.values())
    assert [c.name for c in cases] == ["gain_high", "gain_low", "loss_high", "loss_low", "mixed"]
    signs = {(c.x_win > 0 or c.x_lose > 0, c.x_win < 0 or c.x_lose < 0) for c in cases}
    assert signs == {(True, False), (False, True), (True, True)}
    mixed = LOTTERY_CASES["mixed"]
    assert mixed.expected_value > mixed.sure == 0.0  # positive EV against keeping 0


@pytest.mark.parametrize("name", list(LOTTERY_CASES))
def test_cpt_optimum_matches_brute_force(name):
    c = LOTTERY_CASES[name]
    theta = cpt_optimal_exposure(name, TK92)
    t_grid, v_grid = brute_force_tk92(c)
    ours = cpt_two(
        theta * c.x_win + (1 - theta) * c.sure, c.p, theta * c.x_lose + (1 - theta) * c.sure
    )
    assert ours >= v_grid - 1e-10 * max(1.0, abs(v_grid))
    assert abs(theta - t_grid) <= 1e-4


@pytest.mark.parametrize("name", list(LOTTERY_CASES))
def test_ev_and_tk92_optima_are_far_apart(name):
    """The design promise: in every case the EV and TK92 optima differ by more than 0.9."""
    ev, cpt = ev_optimal_exposure(name), cpt_optimal_exposure(name, TK92)
    assert abs(ev - cpt) > 0.9, (name, ev, cpt)
    # the EV optimum is the CPT optimum of a risk-neutral agent
    assert cpt_optimal_exposure(name, CPTParams.risk_neutral()) == ev


@pytest.mark.parametrize("name", list(LOTTERY_CASES))
def test_tk92_value_has_one_local_maximum(name):
    """The design promise that keeps gradient learners honest: CPT(R(theta)) rises to its
    maximum and then falls (no second, local maximum where a learner could be trapped)."""
    theta = torch.linspace(0.0, 1.0, 2001, dtype=torch.float64)
    v = exposure_cpt_value(name, theta, TK92)
    k = int(v.argmax())
    assert bool((v[1 : k + 1] >= v[:k]).all()) and bool((v[k + 1 :] <= v[k:-1]).all()), name


def test_fourfold_directions_under_tk92():
    """Risk aversion for likely gains and unlikely losses, risk seeking for unlikely gains and
    likely losses, and rejection of the positive-EV mixed gamble."""
    opt = {name: cpt_optimal_exposure(name, TK92) for name in LOTTERY_CASES}
    assert opt["gain_high"] == 0.0 and opt["loss_low"] == 0.0 and opt["mixed"] == 0.0
    assert opt["loss_high"] == 1.0 and opt["gain_low"] > 0.9


def test_reference_point_changes_the_optimum():
    """With ref = 100 (the agent expected the prize) gain_high is all losses: the sure 90.5 is a
    sure loss of 9.5, the prospect a 5% loss of 100, and CPT is risk seeking in losses:
    -2.25 * 9.5^0.88 = -16.3 < -w-(0.05) * 2.25 * 100^0.88 = -14.4."""
    assert cpt_optimal_exposure("gain_high", TK92) == 0.0
    assert cpt_optimal_exposure("gain_high", TK92.replace(ref=100.0)) == 1.0
    assert u(-9.5) < -tk_w(0.05, 0.69) * 2.25 * 100**0.88


def test_case_lottery_and_values():
    out, probs = case_lottery("mixed", torch.tensor([0.0, 0.5, 1.0]))
    assert out.tolist() == [[0.0, 0.0], [55.0, -50.0], [110.0, -100.0]]
    assert probs.tolist() == [[0.5, 0.5]] * 3
    v = exposure_cpt_value("loss_high", 0.25, TK92)
    assert math.isclose(float(v), cpt_two(-0.25 * 100 - 0.75 * 92, 0.95, -0.75 * 92), rel_tol=1e-12)
    assert float(action_to_exposure(torch.tensor(-3.0))) == 0.0
    assert exposure_to_action(0.75) == 0.5
    with pytest.raises(UserError, match="unknown lottery case"):
        ev_optimal_exposure("nope")


# ---------------------------------------------------------------------------------------- env
def test_env_rules_and_reward_distribution():
    env = make_env("lottery", 20_000, seed=3)
    assert env.agent_names == list(LOTTERY_CASES) and env.max_steps == 1
    obs = env.reset()
    assert all(torch.equal(o, torch.eye(5)[i].expand(20_000, 5)) for i, o in enumerate(obs))
    theta = torch.tensor([0.0, 1.0, 0.5, 0.25, 1.0])
    acts = [exposure_to_action(t).expand(20_000, 1) for t in theta]
    new_obs, rew, term, trunc, info = env.step(acts)
    assert term.all() and not trunc.any()
    assert all(torch.equal(a, b) for a, b in zip(info["final_obs"], obs, strict=True))
    cases = list(LOTTERY_CASES.values())
    for i, c in enumerate(cases):
        risky = info["risky_outcome"][:, i]
        assert set(risky.unique().tolist()) <= {c.x_win, c.x_lose}
        want = theta[i] * risky + (1 - theta[i]) * c.sure
        assert torch.allclose(rew[:, i], want)
        freq = float((risky == c.x_win).float().mean())
        assert abs(freq - c.p) < 4 * math.sqrt(c.p * (1 - c.p) / 20_000)
        assert torch.equal(info["metrics"][f"exposure_{c.name}"], info["exposure"][:, i])
    assert bool((rew[:, 0] == 90.5).all())  # theta = 0: the sure amount


def test_env_subset_of_cases():
    env = make_env("lottery", 3, seed=0, cases=["mixed", "gain_low"])
    assert env.agent_names == ["mixed", "gain_low"] and env.obs_dims == [2, 2]
    _, rew, *_ = env.step([torch.full((3, 1), -1.0)] * 2)
    assert rew.tolist() == [[0.0, 6.25]] * 3


def test_pettingzoo_lottery_passes_parallel_api_test():
    pytest.importorskip("pettingzoo")
    from pettingzoo.test import parallel_api_test

    from cptmarl.envs.lottery_pettingzoo import parallel_env

    parallel_api_test(parallel_env(render_mode="ansi"), num_cycles=50)
    parallel_api_test(parallel_env(cases=["gain_low", "mixed"]), num_cycles=50)


def test_pettingzoo_lottery_rules_and_adapter():
    pytest.importorskip("pettingzoo")
    from cptmarl.envs.lottery_pettingzoo import parallel_env
    from cptmarl.envs.pettingzoo_adapter import from_pettingzoo

    env = parallel_env(render_mode="ansi")
    env.reset(seed=0)
    _, rew, term, _, infos = env.step(
        {a: np.array([-1.0], np.float32) for a in env.possible_agents}
    )
    assert rew == {c.name: c.sure for c in LOTTERY_CASES.values()}
    assert all(term.values()) and env.agents == []
    assert "gain_high theta=0.00" in env.render()
    batched = from_pettingzoo(lambda: parallel_env(), 4, seed=1, max_steps=1)
    batched.reset()
    _, rew, term, _, _ = batched.step([torch.ones(4, 1)] * 5)
    assert term.all() and set(rew[:, 4].tolist()) <= {110.0, -100.0}
    with pytest.raises(UserError, match="render_mode"):
        parallel_env(render_mode="rgb")


def test_docs_table_is_what_the_code_prints():
    """docs/envs.md: the lottery snippet prints exactly the documented table."""
    import contextlib
    import io
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "envs.md").read_text()
    match = next(
        m for m in re.finditer(r"```python\n(.*?)```\n", text, re.S) if "LOTTERY_CASES" in m[1]
    )
    lines, started = [], False
    for line in text[match.end() :].splitlines()[1:]:
        if line.startswith("    "):
            started = True
            lines.append(line[4:])
        elif started:
            break
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(match[1], "docs/envs.md", "exec"), {})  # noqa: S102
    assert out.getvalue().strip().splitlines() == lines
    assert len(lines) == 1 + len(LOTTERY_CASES)
