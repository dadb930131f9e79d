"""Training configuration: one flat, typed record of every hyperparameter of a run.

A config is plain data (YAML or a dict). ``load_config`` merges, in order: the defaults below,
a preset or config file (which may name a ``base`` preset), then command-line overrides, and
validates the result so that a typo or an out-of-range value is a one-line ``UserError``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cptmarl.errors import UserError
from cptmarl.training import config_keys, yamlio

ENVS = ("auction", "tag", "spread", "lottery", "casino")
VARIANTS = ("maddpg", "cpt", "observability", "dynamic", "distributional")
CRITIC_INPUTS = ("own", "central")
CRITIC_LAYOUTS = ("default", "pooled", "shared", "shared_pooled")
DISTRIBUTIONS = ("quantile", "mixture")
MIXTURE_LOSSES = ("crps", "unit_mass")
ATOM_PROBS = ("softmax", "sparsemax", "entmax15")
AVERAGE_OF = ("weights", "actions")
CPT_OUTCOMES = ("episode", "return_to_go")
REPLAY_STORAGES = ("memory", "disk")
REPLAY_OBS_DTYPES = ("float32", "float16")
#: Keys a preset may carry that describe it rather than configure training.
PRESET_META_KEYS = ("name", "description", "paper_ref", "provenance", "base", "experiment")


@dataclass(frozen=True)
class AdaptiveConfig:
    """Schedule and weights of the adaptive CPT parameters (paper §5.2)."""

    kappa: float = 1.0e-3  # weight of the Bellman-gap loss L_b
    rho: float = 1.0e-3  # weight of the return loss L_r
    freeze_iterations: int = 20  # no update before this iteration (0-based)
    update_every: int = 10  # then one update every this many iterations
    lr: float = 1.0  # SGD step size (SGD, so that kappa and rho set the step; Adam would not)


@dataclass(frozen=True)
class TrainConfig:
    """Every setting of a training run. Defaults are the paper's (§6.1) and authors' budgets."""

    env: str = "spread"
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    variant: str = "maddpg"
    #: "neutral", a CPT preset name, a mapping of CPT parameters, or a list of those per agent.
    agents: Any = "neutral"
    #: Observability: "all", "self", or per agent the list of agent indices it sees.
    visibility: Any = "all"
    iterations: int = 100
    num_envs: int = 10
    steps_per_iteration: int = 100
    updates_per_iteration: int = 100
    batch_size: int = 128
    buffer_size: int = 200_000
    #: where the replay rows live: "memory" (grown in chunks as rows are stored, up to
    #: buffer_size) or "disk" (memory-mapped files under the run directory's replay/, CPU only)
    replay_storage: str = "memory"
    #: the replay's observations: "float32" (exact) or "float16" (half the memory; inexact:
    #: rounded to 11 significant bits when stored)
    replay_obs_dtype: str = "float32"
    lr_actor: float = 1.0e-4
    lr_critic: float = 1.0e-3
    gamma: float = 0.99
    tau: float = 0.01
    hidden: tuple[int, ...] = (128, 128)
    #: iterations whose updates train the critics only (the actors start from an informed
    #: critic instead of committing, and saturating their tanh, on an untrained one)
    actor_warmup: int = 0
    #: actors: penalise mean relu(|pre-tanh output| - preact_limit)^2 (None: off). A tanh
    #: pushed into saturation has no gradient left to come back with; 2.0 keeps actions inside
    #: [-0.964, 0.964] and costs nothing within it.
    preact_limit: float | None = None
    #: critic-guided action search (docs/learner.md, cptmarl.agents.action_search): on
    #: action_search_rows rows of each batch (all of it if smaller), score this many candidate
    #: actions with the critic (half uniform over the action range, half within
    #: action_search_sigma of the actor's action) by the agent's own objective, and pull the
    #: actor toward the best where it beats the actor's action, with weight
    #: action_search_weight (action units squared); 0: off.
    #: Escapes what a gradient cannot: a flat critic (a bid that never wins) or a local maximum.
    action_search: int = 0
    action_search_rows: int = 32
    action_search_sigma: float = 0.1
    action_search_weight: float = 1.0
    #: keep a uniform average of the actors' weights over the iterations from this fraction
    #: of the run on (0.5: its second half), and save that average as the run's policy (what
    #: evaluate and fixed-policy agents use); None: the last actors. For self-play, whose
    #: learners circle an equilibrium (docs/learner.md).
    average_actor_from: float | None = None
    #: what that average is of: ``weights`` (one network, the running mean of the weights) or
    #: ``actions`` (each averaged iteration's actions on its own observations are recorded, and
    #: the policy is a network fitted to them, as NFSP's average policy; closer to the mean of
    #: the iterates' actions than the weight average, docs/learner.md)
    average_actor_of: str = "weights"
    sigma_start: float = 0.9
    sigma_end: float = 0.1
    #: the probability that a rollout action is drawn uniformly from the action range instead
    #: (per agent, env and step), so that the critics keep seeing actions far from the actors'
    #: (an actor collapsed to a bid that never wins sees nothing else); 0: off
    explore_uniform: float = 0.0
    nu: float = 1.0
    min_terminal: int = 2
    exp_clip: float = 10.0
    grad_clip: float | None = None
    adaptive: AdaptiveConfig = field(default_factory=AdaptiveConfig)
    #: distributional variant: atoms per quantile critic, Huber threshold (return units), and
    #: the critic's input ("own": the agent's observation and action; "central": everyone's).
    n_quantiles: int = 64
    huber_kappa: float = 1.0
    critic_input: str = "own"
    #: how the critics scale with the agents: "default" (the variant's critic per agent: the
    #: paper's, whose cost grows as N^3 where observations grow with N), "pooled" (own
    #: observation and action plus the mean of the others'), "shared" (one network per seed
    #: for all agents, with an agent id), "shared_pooled" (both); docs/learner.md
    critic_layout: str = "default"
    #: "quantile": M = n_quantiles equally likely atoms, quantile-Huber loss (QR-DQN);
    #: "mixture": n_atoms atoms with learned locations and probabilities, CRPS loss.
    distribution: str = "quantile"
    n_atoms: int = 8
    #: how a mixture critic steps: "crps" (its gradient) or "unit_mass" (each atom moves as if
    #: it had unit mass, so atoms whose probability fell near 0 come back; for rare outcomes)
    mixture_loss: str = "crps"
    #: how a mixture critic's logits become atom probabilities: "softmax", or "sparsemax", whose
    #: exact zeros let the critic predict a certain outcome as certain (the sure-win bid; CPT's
    #: weighting is steepest near certainty); docs/learner.md
    atom_probs: str = "softmax"
    #: what a distributional CPT actor values at step t: "episode" (the paper's Phi is over
    #: episode returns): CPT(G_t + gamma^t Z(o_t, a)), G_t the discounted gain of the episode so
    #: far plus the env's endowment; "return_to_go": CPT(Z(o_t, a)). The same in one-shot games.
    cpt_outcome: str = "episode"
    seeds: tuple[int, ...] = (0,)
    device: str = "cpu"
    threads: int = 1
    checkpoint_every: int = 10
    tensorboard: bool = False
    #: run each update as one torch.compile'd graph: compiling costs seconds to a minute at the
    #: first update, and each update is then faster (benchmarks/results/compile.md); results
    #: agree with the eager updates up to float rounding. "auto": compile when the run has at
    #: least COMPILE_MIN_UPDATES updates, and train eagerly where compiling fails.
    compile: bool | str = "auto"
    #: ask torch for deterministic kernels only (torch.use_deterministic_algorithms), so that
    #: a CUDA run repeats itself too; on the CPU runs repeat without it (docs/learner.md,
    #: "Repeatable runs"). A kernel that has no deterministic version then stops the run.
    deterministic: bool = False

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["hidden"] = list(self.hidden)
        d["seeds"] = list(self.seeds)
        return d


_FIELDS = {f.name: f for f in dataclasses.fields(TrainConfig)}
_ADAPTIVE_FIELDS = {f.name for f in dataclasses.fields(AdaptiveConfig)}


def read_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping (YAML 1.2 numbers, see ``cptmarl.training.yamlio``), turning a
    missing or malformed file into a one-line UserError."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"config file {str(path)!r} does not exist")
    try:
        data = yamlio.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise UserError(f"config file {str(path)!r} is not UTF-8 text") from None
    except yamlio.LOAD_ERRORS as exc:
        first = yamlio.first_line(exc)
        raise UserError(f"config file {str(path)!r} is not valid YAML: {first}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise UserError(f"config file {str(path)!r} must hold a mapping, got {type(data).__name__}")
    return data


def _resolve_base(data: Mapping[str, Any], depth: int = 0) -> dict[str, Any]:
    """Expand a ``base: <preset name>`` key: the preset's values, overridden by ``data``."""
    data = dict(data)
    base = data.pop("base", None)
    if base is None:
        return data
    if depth > 8:
        raise UserError("config 'base' chain is longer than 8 (a cycle?)")
    from cptmarl.training.presets import get_preset  # presets are data; loaded on demand

    merged = _resolve_base(get_preset(str(base)), depth + 1)
    merged.update({k: v for k, v in data.items() if k != "adaptive"})
    if "adaptive" in data:
        adaptive = data["adaptive"] or {}
        if not isinstance(adaptive, Mapping):
            raise UserError(f"adaptive must be a mapping, got {adaptive!r}")
        merged["adaptive"] = {**(merged.get("adaptive") or {}), **adaptive}
    return merged


def _check(cond: bool, message: str) -> None:
    if not cond:
        raise UserError(message)


#: Integer settings; ``1e6`` (a float in YAML 1.2) is accepted for them when it is integral.
_INT_KEYS = (
    "iterations",
    "num_envs",
    "steps_per_iteration",
    "updates_per_iteration",
    "batch_size",
    "buffer_size",
    "threads",
    "checkpoint_every",
    "min_terminal",
    "actor_warmup",
    "action_search",
    "action_search_rows",
)
_ADAPTIVE_INT_KEYS = ("freeze_iterations", "update_every")


def _integral(value: Any) -> Any:
    """``1e6`` -> ``1000000``; anything else unchanged (validation judges it)."""
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        return int(value)
    return value


def build_config(data: Mapping[str, Any]) -> TrainConfig:
    """Validate a mapping (meta keys allowed) and build a ``TrainConfig``."""
    data = _resolve_base(data)
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key in PRESET_META_KEYS:
            continue
        if key not in _FIELDS:
            allowed = ", ".join(sorted(_FIELDS))
            raise UserError(f"unknown config key {key!r}; allowed keys: {allowed}")
        kwargs[key] = _integral(value) if key in _INT_KEYS else value
    if "adaptive" in kwargs:
        adaptive = kwargs["adaptive"] or {}
        _check(isinstance(adaptive, Mapping), f"adaptive must be a mapping, got {adaptive!r}")
        unknown = set(adaptive) - _ADAPTIVE_FIELDS
        _check(
            not unknown,
            f"unknown adaptive key(s) {sorted(map(str, unknown))}; "
            f"allowed: {sorted(_ADAPTIVE_FIELDS)}",
        )
        adaptive = {k: _integral(v) if k in _ADAPTIVE_INT_KEYS else v for k, v in adaptive.items()}
        kwargs["adaptive"] = AdaptiveConfig(**adaptive)
    if "agents" in kwargs:
        kwargs["agents"] = _absolute_files(kwargs["agents"])
    if "hidden" in kwargs:
        kwargs["hidden"] = _int_tuple(kwargs["hidden"], "hidden")
    if "seeds" in kwargs:
        kwargs["seeds"] = _int_tuple(kwargs["seeds"], "seeds")
    if "env_kwargs" in kwargs:
        env_kwargs = kwargs["env_kwargs"] or {}
        _check(isinstance(env_kwargs, Mapping), f"env_kwargs must be a mapping, got {env_kwargs!r}")
        bad = [k for k in env_kwargs if not isinstance(k, str) or not k.isidentifier()]
        _check(not bad, f"env_kwargs keys must be option names, got {bad[0]!r}" if bad else "")
        kwargs["env_kwargs"] = dict(env_kwargs)
    config = TrainConfig(**kwargs)
    validate(config)
    return config


#: Agent profile keys that name a file or a run: ``{fit: ...}``, ``{population: ...}``,
#: ``{policy: {checkpoint: ...}}``.
_FILE_KEYS = ("fit", "population", "checkpoint")


def _absolute_files(agents: Any) -> Any:
    """``agents`` with the relative paths its profiles name made absolute (against the current
    directory, where they are read), so that a run's config.yaml still finds them when
    ``cptmarl evaluate``, ``verify`` or ``--resume`` runs from elsewhere."""
    if isinstance(agents, list | tuple):
        return [_absolute_files(a) for a in agents]
    if not isinstance(agents, Mapping):
        return agents
    out = {}
    for key, value in agents.items():
        if key in _FILE_KEYS and isinstance(value, str) and value.strip():
            value = os.path.abspath(value)
        elif key == "policy" and isinstance(value, Mapping):
            value = _absolute_files(value)
        out[key] = value
    return out


def _int_tuple(value: Any, name: str) -> tuple[int, ...]:
    items = [value] if isinstance(value, int | float) else value
    ok = isinstance(items, list | tuple) and all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in items
    )
    out: tuple[int, ...] = ()
    if ok:
        items = [_integral(v) for v in items]
        ok = all(isinstance(v, int) for v in items)
        out = tuple(items)
    _check(ok, f"{name} must be a list of integers, got {value!r}")
    return out


def validate(c: TrainConfig) -> None:
    """Raise a one-line UserError for the first invalid setting of ``c``."""
    from cptmarl.envs.registry import check_env_spec  # syntax only: nothing is imported

    check_env_spec(c.env, ENVS)
    _check(
        isinstance(c.variant, str) and c.variant in VARIANTS,
        f"unknown variant {c.variant!r}; choose one of {', '.join(VARIANTS)}",
    )
    for name in (
        "iterations",
        "num_envs",
        "steps_per_iteration",
        "batch_size",
        "buffer_size",
        "threads",
        "checkpoint_every",
        "min_terminal",
        "actor_warmup",
        "action_search",
        "action_search_rows",
    ):
        value = getattr(c, name)
        minimum = 0 if name in ("iterations", "actor_warmup", "action_search") else 1
        _check(
            isinstance(value, int) and not isinstance(value, bool) and value >= minimum,
            f"{name} must be an integer >= {minimum}, got {value!r}",
        )
    _check(
        isinstance(c.n_quantiles, int)
        and not isinstance(c.n_quantiles, bool)
        and c.n_quantiles >= 2,
        f"n_quantiles must be an integer >= 2, got {c.n_quantiles!r}",
    )
    _check(
        isinstance(c.n_atoms, int) and not isinstance(c.n_atoms, bool) and c.n_atoms >= 2,
        f"n_atoms must be an integer >= 2, got {c.n_atoms!r}",
    )
    _check(
        c.preact_limit is None or (_is_real(c.preact_limit) and c.preact_limit > 0),
        f"preact_limit must be null (off) or a number > 0, got {c.preact_limit!r}",
    )
    _check(
        _is_real(c.explore_uniform) and 0 <= c.explore_uniform < 1,
        f"explore_uniform must be a number in [0, 1), got {c.explore_uniform!r}",
    )
    for name in ("action_search_sigma", "action_search_weight"):
        value = getattr(c, name)
        _check(_is_real(value) and value > 0, f"{name} must be a number > 0, got {value!r}")
    _check(
        c.mixture_loss in MIXTURE_LOSSES,
        f"mixture_loss must be one of {', '.join(MIXTURE_LOSSES)}, got {c.mixture_loss!r}",
    )
    _check(
        c.atom_probs in ATOM_PROBS,
        f"atom_probs must be one of {', '.join(ATOM_PROBS)}, got {c.atom_probs!r}",
    )
    _check(
        c.distribution in DISTRIBUTIONS,
        f"distribution must be one of {', '.join(DISTRIBUTIONS)}, got {c.distribution!r}",
    )
    _check(
        _is_real(c.huber_kappa) and c.huber_kappa > 0,
        f"huber_kappa must be a number > 0, got {c.huber_kappa!r}",
    )
    _check(
        c.cpt_outcome in CPT_OUTCOMES,
        f"cpt_outcome must be one of {', '.join(CPT_OUTCOMES)}, got {c.cpt_outcome!r}",
    )
    _check(
        c.critic_input in CRITIC_INPUTS,
        f"critic_input must be one of {', '.join(CRITIC_INPUTS)}, got {c.critic_input!r}",
    )
    _check(
        c.critic_layout in CRITIC_LAYOUTS,
        f"critic_layout must be one of {', '.join(CRITIC_LAYOUTS)}, got {c.critic_layout!r}",
    )
    _check(
        c.replay_storage in REPLAY_STORAGES,
        f"replay_storage must be one of {', '.join(REPLAY_STORAGES)}, got {c.replay_storage!r}",
    )
    _check(
        c.replay_obs_dtype in REPLAY_OBS_DTYPES,
        f"replay_obs_dtype must be one of {', '.join(REPLAY_OBS_DTYPES)}, "
        f"got {c.replay_obs_dtype!r}",
    )
    _check(
        c.buffer_size >= max(c.num_envs, c.batch_size),
        f"buffer_size ({c.buffer_size}) must be at least num_envs ({c.num_envs}) and "
        f"batch_size ({c.batch_size})",
    )
    _check(
        isinstance(c.updates_per_iteration, int)
        and not isinstance(c.updates_per_iteration, bool)
        and c.updates_per_iteration >= 0,
        f"updates_per_iteration must be an integer >= 0, got {c.updates_per_iteration!r}",
    )
    _check(c.threads <= 1024, f"threads must be at most 1024, got {c.threads}")
    _check(
        c.average_actor_from is None
        or (_is_real(c.average_actor_from) and 0 <= c.average_actor_from < 1),
        f"average_actor_from must be null (off) or a fraction in [0, 1), "
        f"got {c.average_actor_from!r}",
    )
    _check(
        c.average_actor_of in AVERAGE_OF,
        f"average_actor_of must be one of {', '.join(AVERAGE_OF)}, got {c.average_actor_of!r}",
    )
    _check(
        c.average_actor_of == "weights" or c.average_actor_from is not None,
        f"average_actor_of: {c.average_actor_of} needs average_actor_from (the fraction of the "
        "run after which the actors are averaged, e.g. 0.5)",
    )
    _check(
        isinstance(c.tensorboard, bool), f"tensorboard must be true or false, got {c.tensorboard!r}"
    )
    _check(
        isinstance(c.deterministic, bool),
        f"deterministic must be true or false, got {c.deterministic!r}",
    )
    _check(
        isinstance(c.compile, bool) or c.compile == "auto",
        f"compile must be true, false or auto, got {c.compile!r}",
    )
    for name in ("lr_actor", "lr_critic", "tau", "exp_clip"):
        value = getattr(c, name)
        _check(_is_real(value) and value > 0, f"{name} must be a number > 0, got {value!r}")
    _check(_is_real(c.gamma) and 0 <= c.gamma <= 1, f"gamma must be in [0, 1], got {c.gamma!r}")
    _check(_is_real(c.tau) and c.tau <= 1, f"tau must be in (0, 1], got {c.tau!r}")
    for name in ("sigma_start", "sigma_end", "nu"):
        value = getattr(c, name)
        _check(
            _is_real(value) and (value >= 0 or name == "nu"),
            f"{name} must be a number{' >= 0' if name != 'nu' else ''}, got {value!r}",
        )
    _check(
        c.grad_clip is None or (_is_real(c.grad_clip) and c.grad_clip > 0),
        f"grad_clip must be null or a number > 0, got {c.grad_clip!r}",
    )
    _check(
        len(c.hidden) >= 1 and all(h >= 1 for h in c.hidden),
        f"hidden must list at least one layer width >= 1, got {list(c.hidden)}",
    )
    _check(
        len(c.seeds) >= 1 and len(set(c.seeds)) == len(c.seeds) and min(c.seeds) >= 0,
        f"seeds must be distinct integers >= 0, got {list(c.seeds)}",
    )
    _check(
        isinstance(c.device, str)
        and (c.device == "cpu" or re.fullmatch(r"cuda(:[0-9]+)?", c.device) is not None),
        f"device must be 'cpu' or 'cuda[:N]', got {c.device!r}",
    )
    a = c.adaptive
    for name in ("kappa", "rho", "lr"):
        value = getattr(a, name)
        _check(_is_real(value) and value >= 0, f"adaptive.{name} must be >= 0, got {value!r}")
    _check(
        isinstance(a.freeze_iterations, int)
        and not isinstance(a.freeze_iterations, bool)
        and a.freeze_iterations >= 0,
        f"adaptive.freeze_iterations must be an integer >= 0, got {a.freeze_iterations!r}",
    )
    _check(
        isinstance(a.update_every, int)
        and not isinstance(a.update_every, bool)
        and a.update_every >= 1,
        f"adaptive.update_every must be an integer >= 1, got {a.update_every!r}",
    )


def _is_real(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def parse_override(text: str) -> tuple[str, Any]:
    """``key=value`` with a YAML 1.2 value: ``nu=0.5``, ``lr_actor=3e-4``,
    ``env_kwargs.n_agents=4``, ``agents[0].lam=2.5``, ``agents[*].ref=10`` (the key language of
    ``cptmarl.training.config_keys``; the key is checked here, its agents when applied)."""
    if "=" not in text:
        raise UserError(f"override {text!r} must look like key=value")
    key, raw = text.split("=", 1)
    key = key.strip()
    config_keys.parse_key(key, _FIELDS, "--set key")
    try:
        value = yamlio.loads(raw)
    except yamlio.LOAD_ERRORS as exc:
        raise UserError(
            f"override {text!r}: value is not valid YAML ({yamlio.first_line(exc)})"
        ) from None
    return key, value


def _env_agent_count(mapping: Mapping[str, Any]) -> int:
    """The agent count of a (partial) config mapping's env, defaults filled in."""
    env = mapping.get("env", _FIELDS["env"].default)
    from cptmarl.envs.registry import check_env_spec

    check_env_spec(env, ENVS)
    return config_keys.env_agent_count(env, mapping.get("env_kwargs"))


#: ``compile: auto`` compiles runs of at least this many updates (iterations x
#: updates_per_iteration): above the largest break-even of a cold compile (an empty inductor
#: cache) measured for the paper profile's kinds of update, 6900 for Spread's (7300 in an
#: earlier run; benchmarks/results/compile.md); with a warm cache (the same shapes compiled
#: before) the break-evens are 190-1800 updates.
COMPILE_MIN_UPDATES = 8000


def compiles(config: TrainConfig) -> bool:
    """Whether a run compiles its updates: ``compile`` itself, or for ``auto`` whether the run
    has at least ``COMPILE_MIN_UPDATES`` updates."""
    if config.compile == "auto":
        return config.iterations * config.updates_per_iteration >= COMPILE_MIN_UPDATES
    return bool(config.compile)


def load_config(
    source: str | Path | Mapping[str, Any] | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> TrainConfig:
    """Build a config from a file path, a preset name, or a mapping, then apply ``overrides``.

    Override keys are in the key language of ``cptmarl.training.config_keys``
    (``env_kwargs.n_agents``, ``adaptive.kappa``, ``agents[0].lam``, ``agents[*].ref``); they win
    over the source, and are applied broadest first (``agents`` before ``agents[0].lam``).
    """
    if source is None:
        data: dict[str, Any] = {}
    elif isinstance(source, Mapping):
        data = dict(source)
    elif Path(source).suffix in (".yaml", ".yml") or Path(source).exists():
        data = read_yaml(source)
    else:
        data = {"base": str(source)}
    data = _resolve_base(data)
    items = [
        (config_keys.parse_key(key, _FIELDS, "--set key"), value)
        for key, value in (overrides or {}).items()
    ]
    config_keys.apply_keys(data, items, _env_agent_count)
    return build_config(data)


def dump_config(config: TrainConfig, path: Path) -> None:
    from cptmarl.training.io import atomic_write_text

    atomic_write_text(path, yamlio.dumps(config.to_dict()))
