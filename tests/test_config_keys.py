"""One key language for `train --set` and sweep files (cptmarl.training.config_keys)."""

from __future__ import annotations

import pytest

from cptmarl.cli import main
from cptmarl.cpt import CPTParams
from cptmarl.errors import UserError
from cptmarl.sweeps.spec import parse_sweep
from cptmarl.training import yamlio
from cptmarl.training.config import load_config, parse_override

TK = CPTParams.tk92()


def _set(*pairs: str, source=None, **extra):
    """load_config over an auction with tk92 bidders (6 by default), ``pairs`` as --set."""
    base = {"env": "auction", "agents": "tk92", **extra} if source is None else source
    return load_config(base, dict(parse_override(p) for p in pairs))


def test_one_agent_parameter():
    agents = _set("agents[0].lam=2.5").agents
    assert len(agents) == 6 and agents[1:] == ["tk92"] * 5
    assert agents[0]["lam"] == 2.5
    assert (agents[0]["alpha"], agents[0]["gamma"], agents[0]["delta"]) == (
        TK.alpha,
        TK.gamma,
        TK.delta,
    )


def test_every_agent_and_a_slice():
    agents = _set("agents[*].ref=10", "agents[0:2].gamma=0.7").agents
    assert [a["ref"] for a in agents] == [10] * 6
    assert [a["gamma"] for a in agents] == [0.7, 0.7] + [TK.gamma] * 4
    assert all(a["lam"] == TK.lam for a in agents)


def test_keys_apply_broadest_first_whatever_their_order():
    # the agent count set beside the key decides what agents[*] spans
    agents = _set("agents[*].lam=3", "env_kwargs.n_bidders=2").agents
    assert [a["lam"] for a in agents] == [3, 3]
    # a whole agents value given after the parameter is refined, not replacing it
    agents = _set("agents[1].lam=3", "agents=tk92", source={"env": "auction"}).agents
    assert agents[1]["lam"] == 3 and agents[0] == "tk92"


def test_whole_profile_and_mapping_entries():
    config = _set("agents[2]=neutral", "adaptive.kappa=0.5", "env_kwargs.n_bidders=3")
    assert config.agents == ["tk92", "tk92", "neutral"]
    assert config.adaptive.kappa == 0.5 and config.env_kwargs == {"n_bidders": 3}


def test_train_set_on_the_command_line(capsys):
    argv = ["train", "--env", "auction", "--agents", "tk92", "--out", "/nonexistent/never"]
    argv += ["--set", "agents[0].lam=2.5", "--set", "agents[0:2].gamma=0.7"]
    argv += ["--set", "agents[*].ref=10", "--print-config"]
    assert main(argv) == 0
    agents = yamlio.loads(capsys.readouterr().out)["agents"]
    assert agents[0]["lam"] == 2.5 and agents[1]["lam"] == TK.lam
    assert [a["gamma"] for a in agents[:3]] == [0.7, 0.7, TK.gamma]
    assert all(a["ref"] == 10 for a in agents)


def test_sweep_and_set_build_the_same_config():
    base = {"env": "auction", "agents": "tk92", "iterations": 2}
    spec = parse_sweep({"base": base, "grid": {"agents[1:3].lam": [1.5]}, "metrics": ["m"]})
    assert spec.trials[0].mapping["agents"] == _set("agents[1:3].lam=1.5").agents


@pytest.mark.parametrize(
    ("key", "needle"),
    [
        ("agents[6].lam=2.5", "selects no agent; the env has 6 agents (0..5)"),
        ("agents[7:].lam=2.5", "the env has 6 agents"),
        ("agents.lam=1", "name the agents, e.g. agents[*].lam"),
        ("agents[x].lam=1", "an integer, a slice a:b or *"),
        ("agents[0].lamda=2", "'lamda' is not a CPT parameter; an agent's are alpha"),
        ("agents[0].lam.x=2", "one level deep"),
        ("nu[0]=1", "only agents[...] takes an index"),
        ("iterations.x=1", "'iterations' has no entries"),
        ("lerning_rate=1", "unknown config key 'lerning_rate'; allowed keys: action_search"),
        ("agents[0 .lam=1", "is not of the form"),
        ("=1", "non-empty"),
    ],
)
def test_bad_keys_are_one_line_naming_the_key(key, needle):
    with pytest.raises(UserError) as exc:
        _set(key)
    assert needle in str(exc.value) and "\n" not in str(exc.value)


def test_a_neutral_agent_has_no_parameter_to_set():
    with pytest.raises(UserError, match=r"'agents\[0\]\.lam': agents\[0\] is risk-neutral"):
        _set("agents[0].lam=2", source={"env": "auction"})


def test_a_list_of_the_wrong_length_is_named():
    with pytest.raises(UserError, match="lists 2 agent profiles but the env has 6 agents"):
        _set("agents[0].lam=2", source={"env": "auction", "agents": ["tk92", "tk92"]})


def test_bad_key_on_the_cli_is_one_line(capsys):
    argv = ["train", "--env", "auction", "--agents", "tk92", "--out", "/nonexistent/never"]
    assert main([*argv, "--set", "agents[9].lam=2.5", "--print-config"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "agents[9].lam" in err[0] and "6 agents" in err[0]
