"""`cptmarl cpt value` through cptmarl.cli.main."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cptmarl.cli import main

REF = json.loads((Path(__file__).parent / "data" / "cpt_reference_values.json").read_text())
COIN = next(
    c for c in REF["cases"] if c["lottery"] == "mixed_coin_flip_pm100" and c["params"] == "tk92"
)
ARGS = ["cpt", "value", "--outcomes", "100", "-100", "--probs", "0.5", "0.5"]


def close(a, b, rel=1e-9):
    return abs(a - b) <= rel * max(1.0, abs(b))


def test_value_json_matches_reference(capsys):
    assert main([*ARGS, "--preset", "tk92", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert close(out["cpt_value"], COIN["cpt_value"])
    assert close(out["certainty_equivalent"], COIN["certainty_equivalent"])
    for (x, w), (rx, rw) in zip(
        out["decision_weights"], sorted(COIN["decision_weights"]), strict=True
    ):
        assert x == rx and close(w, rw)


def test_value_human_readable(capsys):
    assert main([*ARGS, "--preset", "tk92"]) == 0
    out = capsys.readouterr().out
    assert "CPT value:" in out and "certainty equivalent:" in out and "decision weights" in out
    assert f"{COIN['cpt_value']:.12g}" in out
    assert f"{COIN['certainty_equivalent']:.12g}" in out


def test_explicit_parameters_equal_preset(capsys):
    p = next(p for p in REF["parameter_sets"] if p["name"] == "tk92")
    flags = ["--alpha", p["alpha"], "--beta", p["beta"], "--lam", p["lambda"]]
    flags += [
        "--gamma",
        p["w_plus"]["gamma"],
        "--delta",
        p["w_minus"]["gamma"],
        "--weighting",
        "tk",
    ]
    assert main([*ARGS, *map(str, flags), "--json"]) == 0
    assert close(json.loads(capsys.readouterr().out)["cpt_value"], COIN["cpt_value"])


def test_neutral_preset_and_pwl(capsys):
    assert main([*ARGS, "--preset", "neutral", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["cpt_value"] == 0.0
    pwl = next(p for p in REF["parameter_sets"] if p["w_plus"]["kind"] == "pwl")
    sample_case = REF["sample_cases"][0]
    est = next(e for e in sample_case["estimates"] if e["params"] == pwl["name"])
    n = sample_case["n"]
    lottery = ["--outcomes", *map(str, sample_case["samples"]), "--probs", *[str(1 / n)] * n]
    L = [str(v) for v in pwl["w_plus"]["L"]]
    flags = ["--alpha", "1", "--beta", "1", "--lam", "1", "--weighting", "pwl", "--pwl-gain", *L]
    assert main(["cpt", "value", *lottery, *flags, "--json"]) == 0
    assert close(json.loads(capsys.readouterr().out)["cpt_value"], est["check_discrete_empirical"])


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["cpt", "value", "--outcomes", "1", "2", "--probs", "0.5", "0.6"], "probs must sum to 1"),
        (["cpt", "value", "--outcomes", "1", "2", "--probs", "1"], "same length"),
        ([*ARGS, "--gamma", "0.2"], "gamma=0.2 is below 0.2792"),
        ([*ARGS, "--lam", "-1"], "lam must be finite and > 0"),
        ([*ARGS, "--preset", "nope"], "unknown CPT preset"),
        ([*ARGS, "--pwl-gain", "1", "0"], "need --weighting pwl"),
        ([*ARGS, "--weighting", "pwl"], "needs pwl_gain"),
    ],
)
def test_bad_input_is_one_line(capsys, argv, match):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("cptmarl: error: ") and match in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_fractions_are_accepted(capsys):
    argv = ["cpt", "value", "--outcomes", "1", "2", "3", "--probs", "1/3", "1/3", "1/3"]
    assert main([*argv, "--preset", "neutral", "--json"]) == 0
    assert close(json.loads(capsys.readouterr().out)["cpt_value"], 2.0)


def test_cpt_without_subcommand_prints_help(capsys):
    assert main(["cpt"]) == 0
    assert "value" in capsys.readouterr().out


def test_value_with_ref_matches_reference(capsys):
    ref_file = json.loads(
        (Path(__file__).parent / "data" / "cpt_reference_ref_values.json").read_text()
    )
    case = next(
        c
        for c in ref_file["cases"]
        if c["params"] == "tk92" and c["lottery"] == "coin_pm100" and c["ref"] == 10.0
    )
    assert main([*ARGS, "--preset", "tk92", "--ref", "10", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["params"]["ref"] == 10.0
    assert close(out["cpt_value"], case["cpt_value"])
    assert close(out["certainty_equivalent"], case["certainty_equivalent"])
    assert main([*ARGS, "--ref", "10"]) == 0
    assert "ref=10" in capsys.readouterr().out


@pytest.mark.parametrize("bad", ["nan", "1e999", "ten"])
def test_bad_ref_is_a_one_line_error(bad, capsys):
    with pytest.raises(SystemExit) as exc:
        main([*ARGS, "--ref", bad])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--ref" in err and "Traceback" not in err
