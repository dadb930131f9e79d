"""Numbers as people write them: the YAML 1.2 loader for configs, --set and presets; and fuzzing
the loader and the CLI with generated input (valid config or one-line UserError, never more)."""

from __future__ import annotations

import contextlib
import io
import math
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cptmarl.cli import main
from cptmarl.errors import UserError
from cptmarl.training import yamlio
from cptmarl.training.config import _FIELDS, TrainConfig, load_config, parse_override


@pytest.mark.parametrize(
    "text, value",
    [
        ("3e-4", 3e-4),
        ("1e6", 1e6),
        ("-2.5E+3", -2500.0),
        (".5", 0.5),
        ("-.5", -0.5),
        ("1.", 1.0),
        ("+12", 12),
        ("010", 10),  # YAML 1.1: octal 8
        ("0o17", 15),
        ("0x1F", 31),
        ("1:30", "1:30"),  # YAML 1.1: base 60, i.e. 90
        ("1_000", "1_000"),
        ("2024-01-01", "2024-01-01"),  # YAML 1.1: a date
        ("yes", "yes"),  # YAML 1.1: True
        ("off", "off"),
        ("true", True),
        ("FALSE", False),
        ("~", None),
        ("null", None),
        ("-.inf", -math.inf),
        ("!!str 3e-4", "3e-4"),
        ("!!float 2", 2.0),
    ],
)
def test_scalars_follow_the_yaml_1_2_core_schema(text, value):
    assert yamlio.loads(text) == value
    assert type(yamlio.loads(text)) is type(value)


def test_nan_and_a_round_trip_of_ambiguous_strings():
    assert math.isnan(yamlio.loads(".NaN"))
    for s in ("3e-4", "yes", "1:30", "010", "1.", "null", "True", "0x10"):
        text = yamlio.dumps({"k": s})
        assert yamlio.loads(text) == {"k": s} and yaml.safe_load(text) == {"k": s}


def test_config_file_and_set_take_scientific_notation(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("lr_actor: 3e-4\nlr_critic: 1E-3\nbuffer_size: 1e6\nnu: -2.5E+0\ntau: .5\n")
    c = load_config(path)
    assert (c.lr_actor, c.lr_critic, c.nu, c.tau) == (3e-4, 1e-3, -2.5, 0.5)
    assert c.buffer_size == 1_000_000 and type(c.buffer_size) is int  # integral: accepted
    key, value = parse_override("lr_actor=3e-4")
    assert load_config(None, {key: value}).lr_actor == 3e-4
    assert load_config(None, dict([parse_override("adaptive.kappa=1e-2")])).adaptive.kappa == 0.01
    with pytest.raises(UserError, match="batch_size must be an integer"):
        load_config(None, {"batch_size": 1.5e2 + 0.5})


def test_yaml_1_1_booleans_are_strings_and_rejected_for_boolean_settings(tmp_path):
    with pytest.raises(UserError, match="tensorboard must be true or false, got 'yes'"):
        load_config(None, dict([parse_override("tensorboard=yes")]))
    assert load_config(None, dict([parse_override("tensorboard=true")])).tensorboard is True


def test_cli_set_with_scientific_notation(tmp_path, capsys):
    argv = ["train", "--set", "lr_actor=3e-4", "--set", "buffer_size=1e5", "--nu", "-1e-1"]
    assert main([*argv, "--out", str(tmp_path / "r"), "--print-config"]) == 0
    printed = yamlio.loads(capsys.readouterr().out)
    assert printed["lr_actor"] == 3e-4 and printed["buffer_size"] == 100000
    assert printed["nu"] == -0.1


def test_cli_set_takes_several_keys_after_one_flag(tmp_path, capsys):
    argv = ["train", "--set", "lr_actor=3e-4", "buffer_size=1e5", "--set", "num_envs=32"]
    assert main([*argv, "--out", str(tmp_path / "r"), "--print-config"]) == 0
    printed = yamlio.loads(capsys.readouterr().out)
    assert (printed["lr_actor"], printed["buffer_size"], printed["num_envs"]) == (3e-4, 1e5, 32)


def test_presets_load_with_the_same_loader():
    from cptmarl.training import presets

    presets._load_all.cache_clear()
    for name in presets.list_presets():
        assert isinstance(load_config(name), TrainConfig)


# ------------------------------------------------------------------------------ fuzzing
KEYS = sorted(_FIELDS) + ["adaptive.kappa", "adaptive.update_every", "env_kwargs.n_agents"]
NUMBERS = st.one_of(
    st.integers(-(10**30), 10**30).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.from_regex(r"\A[-+]?(\.[0-9]{1,3}|[0-9]{1,4}(\.[0-9]{0,3})?)([eE][-+]?[0-9]{1,3})?\Z"),
    st.sampled_from([".inf", "-.inf", ".nan", "0x1F", "0o7", "1:30", "1_0", "yes", "on", "~"]),
)
SCALARS = st.one_of(
    NUMBERS,
    st.sampled_from(["auction", "spread", "tag", "cpt", "maddpg", "tk92", "cpu", "cuda:0"]),
    st.sampled_from(["[1, 2]", "[]", "{}", "{a: 1}", "[0, 0]", "!!binary aGk=", "!!int x"]),
    st.sampled_from(["!!timestamp 2001-12-14", "&a 1", "*a", "'", '"', "- 1", "? x", "@x"]),
    st.sampled_from(["examples.my_env:make", "pettingzoo:a.b:c", "a:b:c", "null"]),
    st.text(max_size=12),
)


def _is_valid_or_one_line_error(fn) -> None:
    try:
        assert isinstance(fn(), TrainConfig)
    except UserError as exc:
        assert str(exc) and "\n" not in str(exc), repr(str(exc))


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(st.dictionaries(st.one_of(st.sampled_from(KEYS), st.text(max_size=6)), SCALARS, max_size=6))
def test_generated_config_files_load_or_fail_in_one_line(tmp_path, mapping):
    text = "".join(f"{k}: {v}\n" for k, v in mapping.items())
    path = tmp_path / "generated.yaml"
    path.write_text(text, encoding="utf-8")
    _is_valid_or_one_line_error(lambda: load_config(path))


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=200))
def test_arbitrary_config_text_loads_or_fails_in_one_line(text):
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "c.yaml"
        path.write_text(text, encoding="utf-8")
        _is_valid_or_one_line_error(lambda: load_config(path))


@settings(max_examples=300, deadline=None)
@given(
    st.lists(st.tuples(st.one_of(st.sampled_from(KEYS), st.text(max_size=8)), SCALARS), max_size=4)
)
def test_generated_overrides_load_or_fail_in_one_line(pairs):
    def build():
        overrides = dict(parse_override(f"{k}={v}") for k, v in pairs)
        return load_config(None, overrides)

    _is_valid_or_one_line_error(build)


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    st.lists(st.tuples(st.one_of(st.sampled_from(KEYS), st.text(max_size=8)), SCALARS), max_size=3)
)
def test_cli_with_generated_set_strings(tmp_path, pairs):
    argv = ["train", "--out", str(tmp_path / "never"), "--print-config"]
    for k, v in pairs:
        argv += ["--set", f"{k}={v}"]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse (e.g. a value that looks like a flag)
            code = exc.code
    if code == 0:
        assert isinstance(load_config(yamlio.loads(out.getvalue())), TrainConfig)
    else:
        lines = err.getvalue().strip().splitlines()
        assert code == 2 and len(lines) == 1 and "Traceback" not in err.getvalue(), err.getvalue()
    assert not (tmp_path / "never").exists()


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(st.dictionaries(st.one_of(st.sampled_from(KEYS), st.text(max_size=6)), SCALARS, max_size=5))
def test_cli_with_generated_config_files(tmp_path, mapping):
    path = tmp_path / "generated.yaml"
    path.write_text("".join(f"{k}: {v}\n" for k, v in mapping.items()), encoding="utf-8")
    argv = ["train", "--config", str(path), "--out", str(tmp_path / "never"), "--print-config"]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    if code == 0:
        assert isinstance(load_config(yamlio.loads(out.getvalue())), TrainConfig)
    else:
        lines = err.getvalue().strip().splitlines()
        assert code == 2 and len(lines) == 1 and "Traceback" not in err.getvalue(), err.getvalue()


def _notations(x: float) -> st.SearchStrategy[str]:
    return st.sampled_from([repr(x), f"{x:e}", f"{x:E}", f"{x:.3e}", f"{x:+.6g}", f"{x:.17g}"])


@settings(max_examples=200, deadline=None)
@given(
    st.floats(-1e12, 1e12, allow_nan=False).flatmap(_notations),
    st.floats(-1e12, 1e12, allow_nan=False).flatmap(_notations),
)
def test_cpt_value_takes_numbers_in_any_notation(a, b):
    import json

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["cpt", "value", "--outcomes", a, b, "--probs", "1/2", "1/2", "--json"])
    assert code == 0
    assert json.loads(out.getvalue())["outcomes"] == [float(a), float(b)]
