"""`cptmarl train`: train one config (all its seeds stacked in one process)."""

from __future__ import annotations

import argparse

from cptmarl.commands.arguments import directory_path, whole_number
from cptmarl.training.config import COMPILE_MIN_UPDATES

# the learner's variants, without importing torch for `cptmarl --help`
VARIANTS = ("maddpg", "cpt", "observability", "dynamic", "distributional")

# Flags that map one-to-one onto config keys (None = not given, the config decides).
_FLAG_KEYS = {
    "env": "env",
    "variant": "variant",
    "seeds": "seeds",
    "iterations": "iterations",
    "device": "device",
    "num_envs": "num_envs",
    "batch_size": "batch_size",
    "updates": "updates_per_iteration",
    "nu": "nu",
    "threads": "threads",
    "agents": "agents",
}


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "train",
        help="train MADDPG / CPT-MADDPG on an environment",
        description="Train a run. Settings come from the defaults, then --config (a YAML file "
        "or a preset name, see `cptmarl presets`), then --set key=value, then the flags.",
    )
    p.add_argument(
        "--env",
        default=None,
        metavar="ENV",
        help="auction, tag, spread, your own env as package.module:factory, a PettingZoo "
        "env as pettingzoo:package.module:env_fn, or a single-agent Gymnasium env with Box "
        "actions as gymnasium:ENV_ID, e.g. gymnasium:Pendulum-v1 (modules imported with the "
        "current directory on sys.path; see docs/envs.md)",
    )
    p.add_argument("--variant", choices=VARIANTS, default=None)
    p.add_argument("--config", default=None, help="YAML config file or preset name")
    p.add_argument(
        "--seeds", type=whole_number, nargs="+", default=None, help="seeds, trained stacked"
    )
    p.add_argument("--iterations", type=whole_number, default=None)
    p.add_argument("--device", default=None, help="cpu (default) or cuda[:N]")
    p.add_argument("--num-envs", type=whole_number, default=None)
    p.add_argument("--batch-size", type=whole_number, default=None)
    p.add_argument("--updates", type=whole_number, default=None, help="updates per iteration")
    p.add_argument("--nu", type=float, default=None, help="CPT actor scaling exponent")
    p.add_argument("--threads", type=whole_number, default=None, help="torch intra-op threads")
    p.add_argument(
        "--agents",
        default=None,
        help="risk profile of all agents: neutral or a "
        "CPT preset name (per-agent profiles: use a config file)",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="extend",
        nargs="+",
        default=[],
        metavar="KEY=VALUE",
        help="override config keys (YAML values; several after one --set, or --set again): "
        "lr_actor=3e-4, env_kwargs.n_bidders=3, "
        "agents[0].lam=2.5, agents[0:3].gamma=0.7, agents[*].ref=10 (the keys of sweep files; "
        "see docs/learner.md)",
    )
    p.add_argument("--tensorboard", action="store_true", help="also write TensorBoard events")
    p.add_argument(
        "--compile",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="--compile: run each update as one torch.compile'd graph (faster updates after a "
        "one-off compile of 10-60 s); --no-compile: eager updates. Default (compile: auto): "
        f"compile runs of at least {COMPILE_MIN_UPDATES} updates (docs/learner.md)",
    )
    p.add_argument(
        "--deterministic",
        action="store_true",
        help="deterministic kernels only, so that a CUDA run repeats itself (CPU runs repeat "
        "without it; docs/learner.md)",
    )
    p.add_argument("--out", required=True, type=directory_path, help="run directory")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--print-config",
        action="store_true",
        help="print the resolved config as YAML and exit (trains nothing)",
    )
    p.set_defaults(handler=run)


def config_from_args(args: argparse.Namespace):
    from cptmarl.training.config import load_config, parse_override

    overrides = dict(parse_override(text) for text in args.overrides)
    for flag, key in _FLAG_KEYS.items():
        value = getattr(args, flag)
        if value is not None:
            overrides[key] = value
    if args.tensorboard:
        overrides["tensorboard"] = True
    if args.compile is not None:
        overrides["compile"] = args.compile
    if args.deterministic:
        overrides["deterministic"] = True
    if args.resume and args.config is None and (args.out / "config.yaml").is_file():
        # Resuming without restating the config: the run's own resolved config.
        return load_config(args.out / "config.yaml", overrides)
    return load_config(args.config, overrides)


def run(args: argparse.Namespace) -> int:
    from cptmarl.errors import UserError
    from cptmarl.training.lock import LOCK_FILE, folder_lock
    from cptmarl.training.runner import train

    config = config_from_args(args)
    if args.print_config:
        from cptmarl.training import yamlio

        print(yamlio.dumps(config.to_dict()), end="")
        return 0
    out = args.out
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {str(out)!r} is a file, not a run directory")
    if not args.resume and out.is_dir() and any(p.name != LOCK_FILE for p in out.iterdir()):
        raise UserError(
            f"run directory {str(out)!r} is not empty; pass --resume to continue "
            "it or choose another --out"
        )
    with folder_lock(out):
        # The lock file is the folder's only entry for a new run, and the runner refuses a
        # non-empty folder without resume: resume=True on a folder with no checkpoint trains
        # from scratch, exactly as a new run does.
        train(config, out, resume=True, progress=not args.quiet)
    print(f"run written to {out}  (metrics: {out / 'metrics.csv'})")
    return 0
