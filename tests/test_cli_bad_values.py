"""One check over the whole CLI: every flag of every subcommand, given bad values.

Subcommands and their flags are discovered from the parser (``cli.COMMAND_MODULES`` wired by
``build_parser``). Each bad value replaces the flag's value in a cheap, valid command line of
its subcommand; the result must be a non-zero exit status, exactly one line of output, and no
traceback. Int and float flags get generic bad values from their type, choice flags a value not
among the choices; the others get the specific values in ``SPECIFIC``.
"""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

import pytest
import torch

from cptmarl.cli import COMMAND_MODULES, build_parser, main
from cptmarl.commands.arguments import whole_number

HUGE = "100000000000000000000"
NO_CUDA = [] if torch.cuda.is_available() else ["cuda"]  # asking for a device that is not there


def _walk(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    """``(command path, parser)`` for every subcommand that has no subcommands of its own, or
    flags of its own besides --help (``fit`` runs itself and has ``fit recover``)."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    own = [a for a in parser._actions if a.option_strings and a.nargs != 0]
    if path and (not subs or own):
        yield path, parser
    for action in subs:
        for name, sub in action.choices.items():
            yield from _walk(sub, (*path, name))


COMMANDS = dict(_walk(build_parser()))

# A valid, cheap command line for every subcommand: positionals, then {flag: [values]}.
# {run} is a trained run directory, {tmp} a fresh temporary directory.
BASE: dict[tuple[str, ...], tuple[list[str], dict[str, list[str]]]] = {
    ("cpt", "value"): ([], {"--outcomes": ["100", "-1e2"], "--probs": ["0.5", "0.5"]}),
    ("train",): (
        [],
        {
            "--env": ["auction"],
            "--set": ["env_kwargs.n_bidders=2"],
            "--iterations": ["1"],
            "--num-envs": ["2"],
            "--batch-size": ["2"],
            "--updates": ["1"],
            "--out": ["{tmp}/new-run"],
            "--quiet": [],
        },
    ),
    ("evaluate",): (["{run}"], {"--episodes": ["1"]}),
    ("presets",): ([], {}),
    ("reproduce",): ([], {"--profile": ["tiny"], "--only": ["fig5"], "--out": ["{tmp}/rep"]}),
    ("sweep",): (["{tiny_sweep}"], {"--out": ["{tmp}/sweep"]}),
    ("check",): (["{run}"], {}),
    ("verify",): (
        ["{run}"],
        {
            "--samples": ["10"],
            "--n-obs": ["2"],
            "--n-actions": ["3"],
            "--threads": ["1"],
            "--out": ["{tmp}/verify"],
        },
    ),
    ("fit",): (
        [],
        {"--data": ["tk92-table3"], "--bootstrap": ["0"], "--out": ["{tmp}/fit"], "--quiet": []},
    ),
    ("fit", "recover"): (
        [],
        {"--data": ["tk92-table3"], "--draws": ["2"], "--out": ["{tmp}/rec"], "--quiet": []},
    ),
}

# Bad values for flags whose type does not say what is bad, and extra ones for typed flags.
SPECIFIC: dict[tuple[tuple[str, ...], str], list[str]] = {
    (("cpt", "value"), "--outcomes"): ["1e400", "1", "1 2 3"],
    (("cpt", "value"), "--probs"): ["0.5", "0.7 0.7", "-0.5 1.5", "1/0 1"],
    (("cpt", "value"), "--preset"): ["bogus", ""],
    (("cpt", "value"), "--alpha"): ["0", "-1"],
    (("cpt", "value"), "--lam"): ["0", "-1e-3"],
    (("cpt", "value"), "--gamma"): ["0.1", "-1"],
    (("cpt", "value"), "--pwl-gain"): ["1", "1 2 3 4 5 6 7 8 9 10"],
    (("cpt", "value"), "--pwl-loss"): ["1"],
    (("train",), "--env"): ["bogus", "", "nope_pkg.mod:make", "a:b:c", "examples.my_env:nope"],
    (("train",), "--config"): ["{tmp}/missing.yaml", "no-such-preset", "{tmp}", "{bad_yaml}"],
    (("train",), "--device"): ["tpu", "cuda:x", ""]
    + ([] if torch.cuda.is_available() else ["cuda"]),
    (("train",), "--agents"): ["bogus", ""],
    (("train",), "--set"): [
        "novalue",
        "bogus=1",
        "=1",
        "lr_actor=abc",
        "lr_actor=-3e-4",
        "iterations.x=1",
        "seeds=[a]",
        "tensorboard=yes",
        # (buffer_size=1e15 is a cap now, allocated as rows are stored: a 1-iteration run fits;
        # tests/test_replay.py has the runs that cannot fit even so)
        "replay_storage=ssd",
        "replay_obs_dtype=int8",
        "critic_layout=attention",
        "env_kwargs={nope: 1}",
        "hidden=[0]",
    ],
    (("train",), "--out"): ["{file}", ""],
    (("train",), "--num-envs"): ["0", HUGE],
    (("train",), "--batch-size"): ["0", HUGE],
    (("train",), "--threads"): ["0", HUGE],
    (("train",), "--seeds"): ["1 1"],
    (("evaluate",), "run_dir"): ["{tmp}/missing", "{file}", "{tmp}"],
    (("evaluate",), "--episodes"): ["0", HUGE],
    (("evaluate",), "--render"): ["{file}"],
    (("presets",), "name"): ["bogus", ""],
    (("reproduce",), "--seeds"): ["0", HUGE],
    (("reproduce",), "--only"): ["fig99", ",", "fig5,nope"],
    (("reproduce",), "--out"): ["{file}"],
    (("reproduce",), "--jobs"): ["0"],
    (("reproduce",), "--address"): ["no-port", "127.0.0.1:1"],
    (("sweep",), "file"): ["{tmp}/missing.yaml", "{bad_yaml}", "{tmp}"],
    (("sweep",), "--out"): ["{file}", ""],
    (("sweep",), "--address"): ["", "no-port", "127.0.0.1:1"],
    (("sweep",), "--max-concurrent"): ["0"],
    (("sweep",), "--num-cpus"): ["0"],
    (("sweep",), "--seeds"): ["1 1", "-1"],
    (("sweep",), "--retries"): ["-1"],
    (("check",), "dir"): ["{tmp}/missing", "{file}", "{tmp}", ""],
    (("verify",), "run_dir"): ["{tmp}/missing", "{file}", "{tmp}", ""],
    (("verify",), "--address"): ["no-port", "127.0.0.1:1"],
    (("verify",), "--as"): [
        "tk93",
        "{alpha: -1, beta: 1, lam: 1, gamma: 1, delta: 1}",
        "{alpha: [",
        "{policy: bne}",
        "{tmp}/missing.json",
        "",
    ],
    (("verify",), "--agents"): ["2", "0 7"],
    (("verify",), "--out"): ["{file}", ""],
    (("verify",), "--samples"): ["0", HUGE],
    (("verify",), "--n-obs"): ["0", HUGE],
    (("verify",), "--n-actions"): ["1", HUGE],
    (("verify",), "--iterations"): ["0", HUGE],
    (("verify",), "--br-seeds"): ["0", HUGE],
    (("verify",), "--threads"): ["0", HUGE],
    **{
        (cmd, flag): values
        for cmd in (("fit",), ("fit", "recover"))
        for flag, values in {
            "--data": ["{tmp}/missing.csv", "{tmp}", "{file}", "tk92-tabel3", ""],
            "--fix": ["lam", "bogus=1", "lam=abc", "gamma=0.1", "alpha=-1", "lam=1e999", "=1"],
            "--out": ["{file}", ""],
            "--threads": ["0", HUGE],
            "--starts": ["0", HUGE],
            "--pwl-segments": ["0", "21"],
            "--where": ["female==0", "x", "a=b", "==1", "a==", ""],
        }.items()
    },
    (("fit",), "--test-fraction"): ["1", "-0.1", "abc", "nan", "1/0"],
    (("fit",), "--bootstrap"): [HUGE],
    (("fit", "recover"), "--true"): ["bogus=1", "alpha", "alpha=x", "lam=2"],
    (("fit", "recover"), "--draws"): ["0", HUGE],
}

GENERIC = {
    int: ["abc", "1.5", "-3", "1e3x", "1e999", "-2e0"],
    float: ["abc", "nan", "inf", "-inf", "1e999"],
}


def _flag_name(action: argparse.Action) -> str:
    return action.option_strings[-1] if action.option_strings else action.dest


def _is_number_type(action: argparse.Action):
    if action.type is whole_number:  # integers, also written as 3e2
        return int
    if action.type in GENERIC:
        return action.type
    if getattr(action.type, "__name__", "") in ("_number", "_finite"):  # cpt value's numbers
        return float
    return None


def cases():
    for path, parser in COMMANDS.items():
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction) or action.nargs == 0:
                continue  # help and on/off switches take no value
            flag = _flag_name(action)
            values = list(SPECIFIC.get((path, flag), []))
            kind = _is_number_type(action)
            if kind is not None:
                values += GENERIC[kind]
            if action.choices is not None:
                values.append("bogus-choice")
            for value in values:
                yield pytest.param(path, flag, value, id=f"{' '.join(path)} {flag}={value!r}")


def test_every_subcommand_has_a_base_command_line_and_every_flag_bad_values():
    built = [m for m in COMMAND_MODULES if importlib.util.find_spec(f"cptmarl.commands.{m}")]
    assert set(built) <= {p[0] for p in COMMANDS}, "a command module registered no subcommand"
    missing = [p for p in COMMANDS if p not in BASE]
    assert not missing, f"add a cheap valid command line for {missing} to BASE in this file"
    untested = []
    for path, parser in COMMANDS.items():
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction) or action.nargs == 0:
                continue
            flag = _flag_name(action)
            typed = _is_number_type(action) or action.choices is not None
            if not typed and (path, flag) not in SPECIFIC:
                untested.append(f"{' '.join(path)} {flag}")
    assert not untested, f"give bad values for {untested} in SPECIFIC"


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("cli") / "run"
    argv = ["train", "--env", "auction", "--set", "env_kwargs.n_bidders=2", "--iterations", "1"]
    argv += ["--num-envs", "2", "--batch-size", "2", "--updates", "1", "--quiet"]
    assert main([*argv, "--out", str(run)]) == 0
    return run


@pytest.mark.parametrize("path, flag, value", list(cases()))
def test_bad_value_is_one_line_and_non_zero(path, flag, value, trained_run, tmp_path, capsys):
    capsys.readouterr()
    (tmp_path / "a-file").write_text("not a directory")
    (tmp_path / "bad.yaml").write_text("lr_actor: [unclosed\n")
    fill = {
        "{tmp}": str(tmp_path),
        "{run}": str(trained_run),
        "{file}": str(tmp_path / "a-file"),
        "{bad_yaml}": str(tmp_path / "bad.yaml"),
        "{tiny_sweep}": str(Path(__file__).resolve().parents[1] / "examples/sweeps/tiny.yaml"),
    }

    def sub(text: str) -> str:
        for k, v in fill.items():
            text = text.replace(k, v)
        return text

    positionals, options = BASE[path]
    positionals = list(positionals)
    options = {k: list(v) for k, v in options.items()}
    bad = sub(value).split(" ") if " " in value else [sub(value)]
    parser = COMMANDS[path]
    action = next(a for a in parser._actions if _flag_name(a) == flag)
    if action.option_strings:
        options[flag] = bad
    else:
        index = [_flag_name(a) for a in parser._actions if not a.option_strings].index(flag)
        positionals[index : index + 1] = bad
    argv = [*path, *map(sub, positionals)]
    for f, vals in options.items():
        argv += [f, *map(sub, vals)]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    out = capsys.readouterr()
    text = (out.out + out.err).strip()
    assert code not in (0, None), f"accepted: {argv}\n{text}"
    assert "Traceback" not in text and len(text.splitlines()) == 1, f"{argv}\n{text}"


def test_whole_numbers_are_read_as_people_write_them():
    assert [whole_number(t) for t in ("300", "3e2", "1_000", "-1e3", "2.0")] == [
        300,
        300,
        1000,
        -1000,
        2,
    ]
    for text in ("1.5", "abc", "inf", "nan", "1e999"):
        with pytest.raises(argparse.ArgumentTypeError):
            whole_number(text)
