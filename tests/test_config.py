"""Config loading: defaults < preset/file (with `base:`) < overrides, and clear errors."""

import pytest

from cptmarl.errors import UserError
from cptmarl.training.config import TrainConfig, load_config, parse_override
from cptmarl.training.presets import get_preset


def test_defaults_are_the_papers():
    c = load_config()
    assert (c.lr_actor, c.lr_critic, c.gamma, c.tau, c.hidden) == (
        1e-4,
        1e-3,
        0.99,
        0.01,
        (128, 128),
    )
    assert (c.sigma_start, c.sigma_end, c.nu, c.min_terminal) == (0.9, 0.1, 1.0, 2)
    assert c == TrainConfig()


def test_user_file_based_on_a_preset(tmp_path):
    f = tmp_path / "mine.yaml"
    f.write_text("base: spread-moderate\niterations: 7\nadaptive: {kappa: 0.5}\n")
    c = load_config(f, {"env_kwargs.n_agents": 3, "nu": 0.5})
    preset = get_preset("spread-moderate")
    assert c.iterations == 7 and c.nu == 0.5 and c.adaptive.kappa == 0.5
    assert c.variant == preset["variant"] and c.agents == preset["agents"]
    assert c.env_kwargs["reward"] == preset["env_kwargs"]["reward"]


def test_preset_name_as_source():
    assert load_config("auction-cpt").env == "auction"


@pytest.mark.parametrize(
    "mapping, message",
    [
        ({"iteratons": 3}, "unknown config key 'iteratons'"),
        ({"gamma": 1.5}, "gamma must be in [0, 1]"),
        ({"seeds": [0, 0]}, "seeds must be distinct"),
        ({"adaptive": {"kapa": 1}}, "unknown adaptive key"),
        ({"base": "no-such-preset"}, "no-such-preset"),
        ({"hidden": "wide"}, "hidden must be a list of integers"),
        ({"buffer_size": 64, "batch_size": 128}, "buffer_size (64) must be at least"),
        ({"preact_limit": 0}, "preact_limit must be null (off) or a number > 0, got 0"),
        ({"preact_limit": "high"}, "preact_limit must be null (off) or a number > 0"),
    ],
)
def test_bad_configs_are_one_line_errors(mapping, message):
    with pytest.raises(UserError) as err:
        load_config(mapping)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_parse_override():
    assert parse_override("hidden=[64, 64]") == ("hidden", [64, 64])
    with pytest.raises(UserError, match="key=value"):
        parse_override("nu")
