"""Run named Python calls as Ray Tune trials: local Ray by default, a cluster with ``address``.

Each call ``name -> (fn, args, cpus)`` becomes one trial of a function trainable that runs
``fn(*args)`` and reports its (picklable) return value. A trial that raises, or whose worker
dies, is retried ``retries`` times (Tune's ``FailureConfig(max_failures=...)``) and then
reported with a one-line error; it never stops the other trials. Resuming is the callers'
business: their run directories hold exact checkpoints, so a retried or re-launched call just
continues from disk (Tune's own experiment restore is not used, see docs/sweeps.md).

Ray is an optional extra (``pip install 'cptmarl[ray]'``); without it ``import_ray``
raises a one-line ``UserError`` naming the extra.
"""

from __future__ import annotations

import base64
import os
import re
import socket
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cptmarl.errors import UserError

INSTALL_HINT = "pip install 'cptmarl[ray]'"
_SAFE = re.compile(r"[^A-Za-z0-9._=,+-]")  # characters kept in Tune's trial directory names


@dataclass
class CallOutcome:
    """What one call gave back: its return value, or the error that ended its last attempt."""

    value: Any = None
    error: str | None = None


def import_ray():
    """``(ray, ray.tune)``, or a one-line UserError naming the extra when Ray is missing."""
    try:
        import ray
        from ray import tune
    except ImportError:
        raise UserError(f"Ray Tune is not installed; install the extra: {INSTALL_HINT}") from None
    return ray, tune


def executor_for(
    backend: str, address: str | None, storage: Path, max_concurrent: int | None = None
) -> Callable[[dict[str, tuple]], dict[str, CallOutcome]] | None:
    """The ``executor(calls) -> outcomes`` of ``--backend``/``--address``: None for ``local``,
    [`run_calls`][cptmarl.sweeps.ray_backend.run_calls] on Ray (checked now: the extra is
    installed, a cluster's address is reachable) for ``ray``; a one-line UserError for
    ``--address`` without ``--backend ray``."""
    if address is not None and backend != "ray":
        raise UserError("--address needs --backend ray")
    if backend != "ray":
        return None
    import functools

    import_ray()
    if address is not None:
        check_address(address)
    return functools.partial(
        run_calls, storage=storage, address=address, max_concurrent=max_concurrent
    )


def check_address(address: str) -> None:
    """Fail fast, in one line, when ``host:port`` of a Ray cluster cannot be reached."""
    if address in ("auto", "local"):
        return
    hostport = re.sub(r"^[a-z]+://", "", address)
    host, sep, port = hostport.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise UserError(f"--address {address!r} must look like HOST:PORT (e.g. 10.0.0.1:6379)")
    try:
        with socket.create_connection((host, int(port)), timeout=5):
            pass
    except OSError as exc:
        raise UserError(
            f"cannot reach a Ray cluster at --address {address!r} ({exc.strerror or exc}); "
            "start one with `ray start --head` on its head node"
        ) from None


@contextmanager
def ray_session(address: str | None = None, num_cpus: int | None = None) -> Iterator[None]:
    """Ray for the block: join ``address``, or start a local instance with ``num_cpus`` CPUs
    (default: the machine's cores), and shut it down afterwards. An already initialised Ray
    (e.g. the caller's) is used as it is and left running."""
    ray, _ = import_ray()
    if ray.is_initialized():
        yield
        return
    if address:
        check_address(address)
    # Tune's default result loggers (CSV/JSON/TensorBoard per trial) duplicate our run dirs.
    os.environ.setdefault("TUNE_DISABLE_AUTO_CALLBACK_LOGGERS", "1")
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")
    try:
        ray.init(
            address=address or None,
            num_cpus=None if address else num_cpus,
            include_dashboard=False,
            log_to_driver=False,
            logging_level="ERROR",
        )
    except (ConnectionError, RuntimeError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise UserError(f"cannot start or join Ray (address {address!r}): {first}") from None
    try:
        yield
    finally:
        ray.shutdown()


def one_line_error(error: BaseException) -> str:
    """``"ExcType: first line"`` of the exception that ended a trial (Ray's wrappers peeled)."""
    seen = 0
    while getattr(error, "cause", None) is not None and seen < 5:
        error = error.cause  # RayTaskError / TuneError -> the trainable's own exception
        seen += 1
    text = str(error).strip()
    lines = [ln for ln in text.splitlines() if ln.strip()]
    # Ray's task errors carry a traceback; the last line names the original exception.
    if lines and lines[0].startswith(("ray::", "\x1b", "Traceback")):
        lines = lines[-1:]
    return f"{type(error).__name__}: {lines[0] if lines else ''}".strip()


def _trainable(tune_config: dict[str, Any], calls: dict[str, tuple]) -> None:
    """The Tune function trainable: run the named call and report its pickled return value."""
    from ray import cloudpickle, tune

    fn, args, _ = calls[tune_config["name"]]
    value = fn(*args)
    tune.report({"done": 1, "value": base64.b64encode(cloudpickle.dumps(value)).decode()})


def run_calls(
    calls: dict[str, tuple[Callable[..., Any], tuple, float]],
    storage: Path,
    retries: int = 1,
    max_concurrent: int | None = None,
    address: str | None = None,
    num_cpus: int | None = None,
    log: Callable[[str], None] = print,
) -> dict[str, CallOutcome]:
    """Run every call ``name -> (fn, args, cpus)`` as one Ray Tune trial; see the module doc.

    Args:
        calls: the work; ``fn`` and ``args`` must be picklable, ``cpus`` is the trial's CPU
            reservation (e.g. the config's torch threads).
        storage: Tune's experiment directory goes to ``storage/tune`` (keep it beside the
            results; on a cluster it must be a path every node can write, e.g. NFS).
        retries: reruns of a failing trial (Tune's ``max_failures``).
        max_concurrent: at most this many trials at once (default: as many as the CPUs allow).
        address: an existing cluster (``HOST:PORT`` of ``ray start --head``); default local.
        num_cpus: CPUs of the local Ray instance (default: the machine's cores).

    Returns:
        ``name -> CallOutcome`` for every call.
    """
    if not calls:
        return {}
    _, tune = import_ray()
    from ray import cloudpickle

    names = list(calls)
    cpus = {n: float(calls[n][2]) for n in names}
    if len(set(cpus.values())) != 1:
        raise UserError("every call of one run_calls batch must reserve the same number of CPUs")
    storage = Path(storage).resolve()
    storage.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with ray_session(address, num_cpus):
        trainable = tune.with_resources(
            tune.with_parameters(_trainable, calls=calls), {"cpu": cpus[names[0]]}
        )
        tuner = tune.Tuner(
            trainable,
            param_space={"name": tune.grid_search(names)},
            tune_config=tune.TuneConfig(
                max_concurrent_trials=max_concurrent,
                trial_name_creator=lambda t: t.config["name"],
                trial_dirname_creator=lambda t: _SAFE.sub("-", t.config["name"]),
            ),
            run_config=tune.RunConfig(
                name="tune",
                storage_path=str(storage),
                failure_config=tune.FailureConfig(max_failures=retries),
                verbose=0,
            ),
        )
        grid = tuner.fit()
        outcomes: dict[str, CallOutcome] = {}
        for result in grid:
            if not result.config:  # never started (Tune stopped early, e.g. on Ctrl-C)
                continue
            name = result.config["name"]
            if result.error is not None:
                outcomes[name] = CallOutcome(error=one_line_error(result.error))
            elif "value" not in (result.metrics or {}):
                outcomes[name] = CallOutcome(error="the trial ended without reporting a result")
            else:
                value = cloudpickle.loads(base64.b64decode(result.metrics["value"]))
                outcomes[name] = CallOutcome(value=value)
    failed = sum(o.error is not None for o in outcomes.values())
    log(f"ray: {len(names)} trial(s) in {time.perf_counter() - t0:.1f} s, {failed} failed")
    missing = CallOutcome(error="not run (Ray Tune stopped early; run again to resume)")
    return {n: outcomes.get(n, missing) for n in names}
