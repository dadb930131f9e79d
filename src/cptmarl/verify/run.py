"""`cptmarl verify RUN`: each learned agent's CPT exploitability, written to ``RUN/verify/``.

For every seed and every agent judged, one row of ``epsilon.csv`` per method:

* ``grid`` ([`grid_epsilon`][cptmarl.verify.grid.grid_epsilon]): one-shot envs with an action
  grid (the auction, the lottery, any env that declares ``verify_grid``);
* ``exact`` ([`exact_auction_epsilon`][cptmarl.verify.exact.exact_auction_epsilon]): the auction
  against rivals on one fixed linear rule (``bne``, ``{linear: SLOPE}``);
* ``learned`` ([`learned_epsilon`][cptmarl.verify.learned.learned_epsilon]): any env; a best
  response trained against the frozen others, a lower bound.

Each agent is judged by its own profile (CPT parameters, weighting and reference point; a
risk-neutral or fixed-policy agent by the mean), or by the profile given as ``judge``
(``--as``). The run directory is read only; ``verify/`` is built in a temporary folder beside it
and moved into place whole, so a reader never sees half of it.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import torch

from cptmarl.cpt import CPTParams
from cptmarl.envs import make_env
from cptmarl.envs.base import has_action_grid, is_one_shot
from cptmarl.errors import UserError
from cptmarl.training.io import atomic_write_csv, atomic_write_json
from cptmarl.verify.exact import auction_rival_slope, exact_auction_epsilon
from cptmarl.verify.grid import JointPolicy, grid_epsilon, is_mean_judge

METHODS = ("auto", "grid", "learned", "exact")
F64 = torch.float64
#: Columns of ``epsilon.csv`` (utility units unless ``_ce``: certainty equivalents, money).
EPSILON_COLUMNS = (
    "seed",
    "agent",
    "method",
    "objective",
    "judge",
    "cpt_policy",
    "cpt_best",
    "epsilon",
    "epsilon_ce",
    "ci_low",
    "ci_high",
    "ce_ci_low",
    "ce_ci_high",
    "epsilon_in_sample",
    "n_samples",
    "wall_s",
)
BY_OBS_COLUMNS = (
    "seed",
    "agent",
    "method",
    "obs_label",
    "obs",
    "epsilon",
    "epsilon_ce",
    "action_label",
    "best_action",
    "policy_action",
)
# env seeds of the verifier's two sample sets (apart from training's and evaluation's streams)
_SET_A, _SET_B = 7_770_001, 7_770_002


def parse_judge(text: str | None) -> tuple[str, CPTParams] | None:
    """``--as``: a preset name (``tk92``), ``neutral``, an inline mapping (``{alpha: 0.88, ...}``)
    or the path of a fit's ``params.json``; returns (its label, its parameters)."""
    if text is None:
        return None
    import yaml

    from cptmarl.training.agent_profiles import parse_agent

    text = text.strip()
    if not text:
        raise UserError(
            "--as is empty; give a preset name (e.g. tk92), neutral, a mapping or a "
            "fit's params.json"
        )
    if text.endswith(".json"):
        entry: Any = {"fit": text}
    else:
        try:
            entry = yaml.safe_load(text)
        except yaml.YAMLError:
            raise UserError(
                f"--as {text!r} is not a profile; give a preset name (e.g. tk92), neutral, "
                "a mapping such as '{alpha: 0.88, beta: 0.88, lam: 2.25, gamma: 0.61, "
                "delta: 0.69}' or a fit's params.json"
            ) from None
    risk = parse_agent(entry, "--as")
    if risk.is_fixed:
        raise UserError("--as takes a risk profile to judge by, not a {policy: ...}")
    return text, risk.params if risk.params is not None else CPTParams.risk_neutral()


def learner_joint_policy(learner: Any, chunk: int = 65_536) -> JointPolicy:
    """The run's noise-free joint policy (every seed, every agent; fixed agents their rule) as a
    function of per-agent observations ``[E, d_j]`` -> ``[S, N, E, A]``, in chunks of rows."""

    @torch.no_grad()
    def run(obs: Sequence[torch.Tensor]) -> torch.Tensor:
        pad = torch.nn.functional.pad
        x = torch.stack([pad(o, (0, learner.D - o.shape[-1])) for o in obs])  # [N, E, D]
        S = learner.S
        parts = [
            learner.act(x[:, i : i + chunk].unsqueeze(0).expand(S, -1, -1, -1), 0.0)
            for i in range(0, x.shape[1], chunk)
        ]
        return torch.cat(parts, dim=2)

    return run


def _choose_methods(method: str, env: Any, exact_ok: bool, learned_ok: bool = True) -> list[str]:
    if method not in METHODS:
        raise UserError(f"--method {method!r} is unknown; choose one of {', '.join(METHODS)}")
    grid_ok = has_action_grid(env)
    if method == "auto":
        if grid_ok:
            return ["grid", "exact"] if exact_ok else ["grid"]
        return (["exact"] if exact_ok else []) + (["learned"] if learned_ok else [])
    if method == "grid" and not grid_ok:
        why = "is not one-shot" if not is_one_shot(env) else "declares no action grid"
        raise UserError(
            f"--method grid: env {type(env).__name__} {why} (verify_grid and condition); "
            "use --method learned"
        )
    if method == "exact" and not exact_ok:
        raise UserError(
            "--method exact: no closed form here; exact needs the casino, or the auction with "
            "every rival on one fixed linear rule (bne or {linear: SLOPE}); use --method grid "
            "or learned"
        )
    return [method]


def verify_run(
    run_dir: Path,
    agents: Sequence[int] | None = None,
    judge: str | None = None,
    method: str = "auto",
    out: Path | None = None,
    samples: int = 2500,
    n_obs: int = 100,
    n_actions: int = 201,
    learned_iterations: int | None = None,
    learned_seeds: int = 2,
    threads: int | None = None,
    log: Callable[[str], None] | None = None,
    executor: Callable[[dict[str, tuple]], dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """Verify a finished run; writes ``out`` (default ``run_dir/verify``) and returns a summary.

    Args:
        run_dir: a finished training run (``finished.json``, a policy checkpoint).
        agents: agent indices to judge (default: every agent that learns).
        judge: ``--as`` (see [`parse_judge`][cptmarl.verify.run.parse_judge]); None: each
            agent's own profile.
        method: ``auto`` (grid and, where known, exact for one-shot envs with an action grid;
            learned otherwise), ``grid``, ``learned`` or ``exact``.
        samples: ``M``, outcomes per observation and action in each of the grid's two sets.
        n_obs, n_actions: the grid's observations and candidate actions.
        learned_iterations, learned_seeds: the learned best responses' budget (default: the
            run's iterations) and fresh seeds per run seed (one warm-started seed is added).
        threads: torch's CPU threads (default: the run's ``threads``).
        executor: runs each agent's learned best responses as one call (``cptmarl verify
            --backend ray``: a Ray Tune trial each,
            `cptmarl.sweeps.ray_backend.executor_for`); None: one after another
            here.
    """
    from cptmarl.training.evaluate import load_trained

    run_dir = Path(run_dir)
    log = log or (lambda _msg: None)
    if not (run_dir / "config.yaml").is_file():
        raise UserError(f"{str(run_dir)!r} is not a run directory (no config.yaml)")
    kept = _kept_without_checkpoints(run_dir)
    if kept is None and not (run_dir / "checkpoints").is_dir():
        raise UserError(
            f"run {str(run_dir)!r} keeps no checkpoints (and no policy table of a one-shot "
            "env): nothing to verify; train it again"
        )
    if kept is None and not (run_dir / "finished.json").is_file():
        raise UserError(
            f"run {str(run_dir)!r} is not finished (no finished.json); finish it with "
            f"cptmarl train --out {run_dir} --resume, then verify it"
        )
    _check_counts(
        samples=samples,
        n_obs=n_obs,
        n_actions=n_actions,
        iterations=learned_iterations,
        br_seeds=learned_seeds,
        threads=threads,
    )
    if samples * n_obs > MAX_GRID_COPIES:
        raise UserError(
            f"--samples {samples} x --n-obs {n_obs} = {samples * n_obs} env copies; at most "
            f"{MAX_GRID_COPIES:.0e} (lower one of them)"
        )
    if out is not None and Path(out).exists() and not Path(out).is_dir():
        raise UserError(f"--out {str(out)!r} is a file, not a folder")
    judged = parse_judge(judge)
    if kept is not None:  # a committed run: its policy from its evaluation table
        from cptmarl.training.config import load_config
        from cptmarl.training.setup import build
        from cptmarl.verify.tabulated import tabulated_joint_policy

        if method == "learned":
            raise UserError(
                f"{str(run_dir)!r} keeps no checkpoints, only {kept}: the learned method "
                "needs the actors; train the run again to use it"
            )
        config = load_config(run_dir / "config.yaml")
        setup = build(config)
        env = setup.envs[0]
        joint = None  # the casino's exact method reads its table itself
        if config.env != "casino":
            joint = tabulated_joint_policy(
                run_dir, config.env, list(config.seeds), setup.agent_names, setup.learner.A, env
            )
        source = f"{kept} (linear between integer values)" if config.env == "auction" else kept
        policy_iteration = int(config.iterations)
    else:
        config, setup, policy = load_trained(run_dir)
        joint = learner_joint_policy(setup.learner)
        source = "checkpoint"
        policy_iteration = int(policy["iteration"])
    if threads is not None:
        config = dataclasses.replace(config, threads=threads)  # the learned BRs' too
        torch.set_num_threads(threads)
    env0 = setup.envs[0]
    names, risks, S = setup.agent_names, setup.risks, len(config.seeds)
    chosen = _choose_agents(agents, risks, names)
    out = Path(out) if out is not None else run_dir / "verify"
    rows: list[dict[str, Any]] = []
    by_obs: list[dict[str, Any]] = []
    plans = {}  # agent -> (label, params, rival slope, methods)
    for i in chosen:
        label, params = judged if judged is not None else _own_judge(risks[i])
        slope = None
        if config.env == "auction":
            rivals = [risks[j].policy for j in range(len(names)) if j != i]
            slope = auction_rival_slope(rivals, len(names))
        exact_ok = slope is not None or config.env == "casino"
        plans[i] = (label, params, slope, _choose_methods(method, env0, exact_ok, kept is None))
    judged_by_learning = {i: plan[1] for i, plan in plans.items() if "learned" in plan[3]}
    learned = {}
    if judged_by_learning:
        from cptmarl.verify.learned import learned_epsilons

        learned = learned_epsilons(
            run_dir, config, judged_by_learning, learned_iterations, learned_seeds, log, executor
        )
    for i, (label, params, slope, methods) in plans.items():
        objective = "mean" if is_mean_judge(params) else "cpt"
        for m in methods:
            log(f"verify: {names[i]} ({label}) by {m} ...")
            common = {"agent": names[i], "method": m, "objective": objective, "judge": label}
            start = time.perf_counter()
            if m == "learned":
                results, wall = learned[i]
                wall /= S
                for s, r in zip(config.seeds, results, strict=True):
                    rows.append(_row(s, common, r, wall))
                continue
            if m == "exact" and config.env == "casino":
                results, states = _exact_casino(run_dir, setup, i, params, kept is not None)
                wall = (time.perf_counter() - start) / S
                for s, r in zip(config.seeds, results, strict=True):
                    rows.append(_row(s, common, r, wall))
                    by_obs.extend(_casino_obs_rows(s, common, states, r))
                continue
            grid = env0.verify_grid(i, n_obs=n_obs, n_actions=n_actions)
            if m == "grid":
                env = make_env(
                    config.env,
                    grid.observations.shape[0] * samples,
                    setup.device,
                    None,
                    **dict(config.env_kwargs),
                )
                results = grid_epsilon(env, grid, joint, i, [params] * S, samples, (_SET_A, _SET_B))
            else:
                results = _exact(setup, grid, joint, i, params, slope)
            wall = (time.perf_counter() - start) / S
            for s, r in zip(config.seeds, results, strict=True):
                rows.append(_row(s, common, r, wall))
                by_obs.extend(_obs_rows(s, common, grid, r))
    summary = {
        "run": str(run_dir),
        "policy_iteration": policy_iteration,
        "policy_source": source,
        "agents": [names[i] for i in chosen],
        "judge": judge or "own",
        "method": method,
        "samples": samples,
        "n_obs": n_obs,
        "n_actions": n_actions,
        "rows": rows,
    }
    _write(out, rows, by_obs, summary, config)
    return summary


#: The settings' ranges: (least, most); the most keeps one call within memory and hours.
COUNT_RANGES = {
    "samples": (10, 1_000_000),
    "n_obs": (1, 10_000),
    "n_actions": (2, 10_000),
    "iterations": (1, 1_000_000),
    "br_seeds": (1, 64),
    "threads": (1, 256),
}
#: The grid's env copies (observations x samples) in one call.
MAX_GRID_COPIES = 20_000_000


def _check_counts(**values: Any) -> None:
    """One line for the first setting outside its range (None: the default, not checked)."""
    for name, value in values.items():
        if value is None:
            continue
        low, high = COUNT_RANGES[name]
        flag = "--" + name.replace("_", "-")
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise UserError(f"{flag} must be an integer in [{low}, {high}], got {value!r}")


def _kept_without_checkpoints(run_dir: Path) -> str | None:
    """The evaluation table a run without checkpoints keeps its one-shot policy in (a committed
    reproduction's run), or None."""
    from cptmarl.training.config import load_config
    from cptmarl.verify.tabulated import TABLES, has_policy_table

    if (run_dir / "checkpoints").is_dir():
        return None
    env = load_config(run_dir / "config.yaml").env
    return TABLES[env] if has_policy_table(run_dir, env) else None


def _choose_agents(agents: Sequence[int] | None, risks: list[Any], names: list[str]) -> list[int]:
    n = len(names)
    if agents is None:
        chosen = [i for i, r in enumerate(risks) if not r.is_fixed]
        return chosen
    bad = [a for a in agents if isinstance(a, bool) or not isinstance(a, int) or not 0 <= a < n]
    if bad:
        raise UserError(
            f"--agents {bad[0]!r} is out of range; this run's agents are 0..{n - 1} "
            f"({', '.join(names)})"
        )
    return list(dict.fromkeys(agents))


def _own_judge(risk: Any) -> tuple[str, CPTParams]:
    if risk.params is None:
        return "own (neutral)", CPTParams.risk_neutral()
    return "own (cpt)", risk.params


def _exact(setup, grid, joint, i, params, slope) -> list[Any]:
    """Exact auction ε for every seed: the policy's bids at the grid's values, then theory."""
    from cptmarl.envs.auction import action_to_bid

    env = make_env(
        "auction", grid.observations.shape[0], setup.device, 0, **dict(setup.config.env_kwargs)
    )
    acts = joint(_conditioned_obs(env, i, grid.observations))  # [S, N, K, A]
    bids = action_to_bid(acts[:, i, :, 0], env.v_max).cpu()
    n = env.n_agents
    return [
        exact_auction_epsilon(grid, bids[s], params, n - 1, slope, env.v_max)
        for s in range(bids.shape[0])
    ]


def _exact_casino(run_dir: Path, setup, i: int, params, from_table: bool):
    """Exact casino ε of agent ``i`` for every seed (``cptmarl.verify.exact_casino``), from its
    exposures on T6's grid: the run's ``eval/policy.csv``, or its actors evaluated there."""
    from cptmarl.training.evaluate import casino_policy_rows
    from cptmarl.verify.exact_casino import exact_casino_epsilon
    from cptmarl.verify.tabulated import read_table

    config, env = setup.config, setup.envs[0]
    name = setup.agent_names[i]
    if from_table:
        rows = [r for r in read_table(run_dir / "eval" / "policy.csv") if r["agent"] == name]
    else:
        rows = casino_policy_rows(setup.learner, env, config.seeds, setup.agent_names)
        rows = [r for r in rows if r["agent"] == name]
    rules = env.config
    gains = sorted({float(r["gain"]) for r in rows})
    theta = torch.full((len(config.seeds), rules.rounds, len(gains)), float("nan"), dtype=F64)
    for r in rows:
        seed = int(r["seed"])
        if seed in config.seeds:
            s = config.seeds.index(seed)
            theta[s, int(r["round"]), gains.index(float(r["gain"]))] = float(r["theta"])
    if theta.isnan().any():
        raise UserError(f"the casino policy of {name!r} misses states of its grid; evaluate again")
    g = torch.tensor(gains, dtype=F64)
    kw = dict(rounds=rules.rounds, p_win=rules.p_win, odds=rules.odds, stake=rules.stake)
    results = [exact_casino_epsilon(theta[s], g, params, **kw) for s in range(theta.shape[0])]
    states = [(t, gain) for t in range(rules.rounds) for gain in gains]
    return results, states


def _casino_obs_rows(seed: int, common: dict[str, Any], states, r: Any) -> list[dict[str, Any]]:
    return [
        {
            "seed": seed,
            "agent": common["agent"],
            "method": common["method"],
            "obs_label": f"gain at round {t}",
            "obs": _num(gain),
            "epsilon": _num(r.by_obs_epsilon[k]),
            "epsilon_ce": _num(r.by_obs_epsilon_ce[k]),
            "action_label": "exposure",
            "best_action": _num(r.best_action[k]),
            "policy_action": _num(r.policy_action[k]),
        }
        for k, (t, gain) in enumerate(states)
    ]


def _conditioned_obs(env: Any, agent: int, observations: torch.Tensor) -> list[torch.Tensor]:
    env.reset(0)
    return env.condition(agent, observations.to(env.device))


def _row(seed: int, common: dict[str, Any], r: Any, wall: float) -> dict[str, Any]:
    ci = getattr(r, "ci", (r.epsilon, r.epsilon))
    ci_ce = getattr(r, "ci_ce", (r.epsilon_ce, r.epsilon_ce))
    return {
        "seed": seed,
        **common,
        "cpt_policy": _num(r.cpt_policy),
        "cpt_best": _num(r.cpt_best),
        "epsilon": _num(r.epsilon),
        "epsilon_ce": _num(r.epsilon_ce),
        "ci_low": _num(ci[0]),
        "ci_high": _num(ci[1]),
        "ce_ci_low": _num(ci_ce[0]),
        "ce_ci_high": _num(ci_ce[1]),
        "epsilon_in_sample": _num(getattr(r, "epsilon_in_sample", r.epsilon)),
        "n_samples": int(getattr(r, "n_samples", 0)),
        "wall_s": round(wall, 3),
    }


def _obs_rows(seed: int, common: dict[str, Any], grid: Any, r: Any) -> list[dict[str, Any]]:
    return [
        {
            "seed": seed,
            "agent": common["agent"],
            "method": common["method"],
            "obs_label": grid.obs_label,
            "obs": _num(grid.obs_values[k]),
            "epsilon": _num(r.by_obs_epsilon[k]),
            "epsilon_ce": _num(r.by_obs_epsilon_ce[k]),
            "action_label": grid.action_label,
            "best_action": _num(r.best_action[k]),
            "policy_action": _num(r.policy_action[k]),
        }
        for k in range(grid.obs_values.shape[0])
    ]


def _num(x: Any) -> float:
    return round(float(x), 6)


def _write(out: Path, rows, by_obs, summary, config) -> None:
    """Build the folder beside ``out`` and move it into place (the old one only then goes)."""
    from cptmarl.verify.report import write_figure, write_report

    def fill(tmp: Path) -> None:
        atomic_write_csv(tmp / "epsilon.csv", EPSILON_COLUMNS, rows)
        if by_obs:
            atomic_write_csv(tmp / "by_observation.csv", BY_OBS_COLUMNS, by_obs)
        atomic_write_json(tmp / "verify.json", summary)
        figure = write_figure(tmp / "epsilon.png", rows, by_obs)
        write_report(tmp / "report.md", summary, rows, config, figure)

    _write_folder(out, fill)


def _staging(out: Path) -> Path:
    """The folder beside ``out`` where its new contents are built (emptied first). Staging
    folders of verify processes that died (killed mid-run) are removed on the way."""
    out.parent.mkdir(parents=True, exist_ok=True)
    for stale in out.parent.glob(f".{out.name}.*-*"):
        pid = stale.name.rsplit("-", 1)[-1]
        if pid.isdigit() and not _alive(int(pid)):
            shutil.rmtree(stale, ignore_errors=True)
    tmp = out.parent / f".{out.name}.tmp-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    return tmp


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _write_folder(out: Path, fill: Callable[[Path], None], tmp: Path | None = None) -> None:
    """``fill(tmp)`` in the staging folder, then the folder moved into place whole (the old
    ``out`` goes only then); a failed write is one line naming ``out``, and leaves ``out`` as
    it was."""
    tmp = tmp or _staging(out)
    try:
        fill(tmp)
        old = out.parent / f".{out.name}.old-{os.getpid()}"
        if out.exists():
            os.replace(out, old)
        os.replace(tmp, out)
        shutil.rmtree(old, ignore_errors=True)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise UserError(f"cannot write {str(out)!r}: {exc.strerror or exc}") from None


def verify_reproduction(
    folder: Path, out: Path | None = None, log: Callable[[str], None] | None = None, **options: Any
) -> dict[str, Any]:
    """``cptmarl verify`` of every run of a reproduction folder (``folder/runs/*``), with each
    run's own settings; writes ``out`` (default ``folder/verify``): ``epsilon.csv`` (a ``run``
    column first), ``report.md`` (one line per run and agent: the worst seed) and each run's own
    folder under ``runs/``. Runs that cannot be verified (a sequential env kept without
    checkpoints: ``learned`` needs the actors) are listed with the reason."""
    folder = Path(folder)
    log = log or (lambda _msg: None)
    runs = sorted(p.parent for p in (folder / "runs").glob("*/config.yaml"))
    if not runs:
        raise UserError(f"{str(folder)!r} holds no runs/*/config.yaml: not a reproduction folder")
    out = Path(out) if out is not None else folder / "verify"
    rows: list[dict[str, Any]] = []
    skipped: list[tuple[str, str]] = []
    tmp = _staging(out)
    for run in runs:
        try:
            summary = verify_run(run, out=tmp / "runs" / run.name, log=log, **options)
        except UserError as exc:
            skipped.append((run.name, str(exc)))
            log(f"verify: {run.name}: not verified ({exc})")
            continue
        rows.extend({"run": run.name, **r} for r in summary["rows"])

    def fill(tmp: Path) -> None:
        from cptmarl.verify.report import write_reproduction_report

        atomic_write_csv(tmp / "epsilon.csv", ("run", *EPSILON_COLUMNS), rows)
        write_reproduction_report(tmp / "report.md", folder, rows, skipped)

    _write_folder(out, fill, tmp)
    return {"rows": rows, "skipped": skipped, "out": str(out)}
