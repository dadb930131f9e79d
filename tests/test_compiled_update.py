"""``compile: true``: the update as one torch.compile'd graph agrees with the eager update.

Each case compiles two small graphs (with and without the actor step), 10-40 s on 2 cores.
"""

from __future__ import annotations

import os
import shutil

import pytest
import torch

from cptmarl.errors import UserError
from cptmarl.training.config import COMPILE_MIN_UPDATES, compiles, load_config
from cptmarl.training.runner import Trainer

LOSSES = ("loss/critic/", "loss/actor/")

CASES = {
    # Spread, CPT actor scaling, per-network gradient clipping, a critic warm-up iteration
    "cpt": dict(
        env="spread",
        env_kwargs={"max_steps": 8},
        variant="cpt",
        agents="tk92",
        grad_clip=0.5,
        steps_per_iteration=8,
    ),
    # auction, distributional mixture critic with unit-mass steps, one fixed Bayes-Nash bidder
    "distributional": dict(
        env="auction",
        env_kwargs={"n_bidders": 2},
        variant="distributional",
        distribution="mixture",
        mixture_loss="unit_mass",
        preact_limit=2.0,
        agents=["tk92", {"policy": "bne"}],
        steps_per_iteration=4,
    ),
    # casino, quantile critic (the fused pairwise loss, and ranks by a custom-op argsort) with
    # the episode outcome (gain so far + discounted return to go)
    "quantile": dict(
        env="casino",
        variant="distributional",
        distribution="quantile",
        n_quantiles=16,
        agents="tk92",
        steps_per_iteration=4,
        actor_warmup=0,  # one graph to compile (the cpt case covers the warm-up's)
    ),
}


#: the scaling critic layouts (slow: two more compiles)
LAYOUT_CASES = {
    # Spread, observability targets, one shared critic on pooled inputs, mixed profiles
    "shared_pooled": dict(
        env="spread",
        env_kwargs={"max_steps": 8},
        variant="observability",
        agents=["tk92", "neutral", "tk92"],
        critic_layout="shared_pooled",
        steps_per_iteration=8,
    ),
    # Spread, distributional mixture critics on pooled inputs
    "pooled": dict(
        env="spread",
        env_kwargs={"max_steps": 8},
        variant="distributional",
        distribution="mixture",
        agents="tk92",
        critic_layout="pooled",
        steps_per_iteration=8,
    ),
}


def config(case: str, **kw):
    base = dict(
        iterations=3,
        actor_warmup=1,
        num_envs=4,
        updates_per_iteration=3,
        batch_size=16,
        hidden=[16, 16],
        seeds=[0, 1],
    )
    return load_config({**base, **{**CASES, **LAYOUT_CASES}[case], **kw})


#: inductor compiles C++ on the CPU; without a compiler `compile: true` stops with a one-line
#: error (tested below), and there is nothing to compare
HAS_CXX = any(shutil.which(c) for c in (os.environ.get("CXX", "g++"), "g++", "c++", "clang++"))


@pytest.mark.skipif(not HAS_CXX, reason="torch.compile needs a C++ compiler on the CPU")
@pytest.mark.parametrize("case", sorted(CASES))
def test_compiled_update_agrees_with_eager(case):
    _compare_compiled_with_eager(case, "cpu")


@pytest.mark.slow
@pytest.mark.skipif(not HAS_CXX, reason="torch.compile needs a C++ compiler on the CPU")
@pytest.mark.parametrize("case", sorted(LAYOUT_CASES))
def test_compiled_update_agrees_with_eager_in_the_scaling_critic_layouts(case):
    _compare_compiled_with_eager(case, "cpu")


@pytest.mark.cuda
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
@pytest.mark.parametrize("case", sorted(CASES))
def test_compiled_update_agrees_with_eager_on_cuda(case):
    _compare_compiled_with_eager(case, "cuda")


def _compare_compiled_with_eager(case: str, device: str) -> None:
    runs = {}
    for compiled in (False, True):
        t = Trainer(config(case, compile=compiled, device=device))
        for _ in range(3):
            t.run_iteration()
        runs[compiled] = t
    eager, comp = runs[False], runs[True]
    checked = 0
    for a, b in zip(eager.rows, comp.rows, strict=True):
        for k, v in a.items():
            if k.startswith(LOSSES):
                assert b[k] == pytest.approx(v, rel=1e-4, abs=1e-5), k
                checked += 1
    assert checked > 0
    for name in ("actor", "critic", "target_actor"):
        for p, q in zip(
            getattr(eager.setup.learner, name).tensors(),
            getattr(comp.setup.learner, name).tensors(),
            strict=True,
        ):
            torch.testing.assert_close(q, p, rtol=1e-4, atol=1e-5)
    # the compiled path stepped the optimisers' own state (what checkpoints save)
    opt = comp.setup.learner.critic_opt
    assert all(float(s["step"]) == 3 * 3 for s in opt.state.values())


@pytest.mark.skipif(not HAS_CXX, reason="torch.compile needs a C++ compiler on the CPU")
def test_many_compiled_learners_in_one_process(monkeypatch):
    """A sweep worker or a serial reproduction trains run after run in one process: each
    learner's graph is its own, so none hits dynamo's recompile limit (8 per code object; here
    lowered to 1, and made an error, so that 2 learners show what 9 would: a second learner
    sharing the first one's code object would need a second graph of it)."""
    monkeypatch.setattr(torch._dynamo.config, "recompile_limit", 1)
    monkeypatch.setattr(torch._dynamo.config, "fail_on_recompile_limit_hit", True)
    for seed in range(2):
        t = Trainer(config("cpt", compile=True, actor_warmup=0, seeds=[seed]))
        t.run_iteration()
        assert t.setup.learner._compiled_once


def test_compile_is_true_false_or_auto():
    with pytest.raises(UserError, match="compile must be true, false or auto, got 'fast'"):
        load_config({"compile": "fast"})
    assert load_config({}).compile == "auto"


def test_auto_compiles_runs_long_enough_to_repay_the_compile():
    n = COMPILE_MIN_UPDATES
    assert compiles(load_config({"iterations": 100, "updates_per_iteration": -(-n // 100)}))
    assert not compiles(load_config({"iterations": 1, "updates_per_iteration": n - 1}))
    assert not compiles(load_config({"iterations": 1000, "compile": False}))
    assert compiles(load_config({"iterations": 1, "compile": True}))
    # what the CLI's flags set
    from cptmarl.cli import build_parser
    from cptmarl.commands.train import config_from_args

    def flag(*extra):
        args = build_parser().parse_args(["train", "--out", "r", *extra])
        return config_from_args(args).compile

    assert (flag(), flag("--compile"), flag("--no-compile")) == ("auto", True, False)


def test_auto_trains_eagerly_where_compiling_fails(tmp_path, capsys, monkeypatch):
    """compile: auto on a run long enough to compile, where torch.compile cannot work: one
    line on stderr, and the run trains (eagerly) to the end."""
    from cptmarl.cli import main

    monkeypatch.setattr(torch, "compile", _broken_compile)
    monkeypatch.setattr("cptmarl.training.config.COMPILE_MIN_UPDATES", 2)
    argv = ["train", "--env", "spread", "--iterations", "2", "--num-envs", "2", "--quiet"]
    argv += ["--batch-size", "8", "--set", "steps_per_iteration=8", "--updates", "2"]
    argv += ["--out", str(tmp_path / "r")]
    assert main(argv) == 0
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "compile: auto: compiling the update failed" in err[0], err
    assert "no working C++ compiler" in err[0] and "training eagerly" in err[0]
    assert (tmp_path / "r" / "finished.json").exists()


def _broken_compile(fn, **kwargs):
    """A stand-in for torch.compile where it cannot work (as without a C++ compiler)."""

    def call(*args, **kw):
        raise RuntimeError("InductorError: no working C++ compiler found\n(long details)")

    return call


def test_a_failing_compile_is_a_one_line_error(tmp_path, capsys, monkeypatch):
    """Where torch.compile cannot work (here: a stand-in failure, as without a C++ compiler)."""
    from cptmarl.cli import main

    monkeypatch.setattr(torch, "compile", _broken_compile)
    argv = ["train", "--env", "spread", "--iterations", "1", "--num-envs", "2", "--compile"]
    argv += ["--batch-size", "8", "--set", "steps_per_iteration=8", "--quiet"]
    argv += ["--out", str(tmp_path / "r")]
    assert main(argv) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "compile: true failed while compiling the update" in err[0]
    assert "no working C++ compiler" in err[0] and "compile: false" in err[0]
