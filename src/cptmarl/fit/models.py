"""What a fit predicts, from parameters kept valid by construction.

A [`ModelSpec`][cptmarl.fit.models.ModelSpec] says which model is fitted (``cpt``, ``eu`` or
``ev``), with which
weighting, and which parameters are free, fixed or tied. The optimiser works on an
unconstrained vector ``z`` ``[S, k]`` (``S`` parameter sets at once: starts, bootstrap
resamples, recovery draws); [`ModelSpec.natural`][cptmarl.fit.models.ModelSpec.natural] maps it to
the natural parameters, each
inside its bounds ([`BOUNDS`][cptmarl.fit.models.BOUNDS]), so every set the optimiser tries is a
valid
[`CPTParams`][cptmarl.cpt.CPTParams] (e.g. TK weighting keeps ``gamma >= 0.2792``):

* bounded parameters: ``lo + (hi - lo) * sigmoid(z)``; ``lam`` and ``phi`` on a log scale;
* ``pwl`` weighting: a continuous piecewise-linear ``w`` with knots at ``0, 1/n, ..., 1``
  whose increments are ``softmax([0, z_1, ..., z_{n-1}])`` (positive, summing to 1: ``w`` is
  increasing from 0 to 1).

Predictions ([`predict`][cptmarl.fit.models.predict]) use the exact CPT values of
[`cptmarl.cpt.cpt_value_batched`][cptmarl.cpt.cpt_value_batched]
for all rows and sets at once (parameters ``[S, 1, 1]`` against lotteries ``[N, m]``):

* ``ce``: ``CE = ref + u^{-1}(V)`` ([`cptmarl.cpt.inverse_utility`][cptmarl.cpt.inverse_utility]),
money units;
* ``choice``: the logit ``eta = phi * (V(B) - V(A))`` of choosing B (``P(B) = sigmoid(eta)``).

A ``pwl`` weighting is linear in its knot increments, and CPT's decision weights are linear in
``w``, so ``V = sum_k d+_k V+(ramp_k) + sum_k d-_k V-(ramp_k)``: each ``ramp_k`` (0 below knot
``k-1``, 1 above knot ``k``, linear between) is itself a valid pwl weighting, and ``V+``/``V-``
are the gain and loss parts, each the exact value of the lottery with the other domain's
outcomes moved to the reference point (value 0, the other side's weights unchanged).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import torch

from cptmarl.cpt import (
    TK_MIN_GAMMA,
    CPTParams,
    cpt_value_batched,
    inverse_utility,
    tk_weight,
    weight_gain,
    weight_loss,
)
from cptmarl.errors import UserError
from cptmarl.fit.data import FitData, Lotteries
from cptmarl.fit.tk92 import PUBLISHED

F64 = torch.float64
MODELS = ("cpt", "eu", "ev")
FIT_WEIGHTINGS = ("tk", "prelec", "pwl", "identity", "llo", "prelec2")
#: The families with a curvature per domain (``gamma``, ``delta``).
CURVED = ("tk", "prelec", "llo", "prelec2")
#: The families that add an elevation per domain.
TWO_PARAMETER = ("llo", "prelec2")
#: The scalar parameters, in the order of ``z``'s columns (pwl knots follow).
SCALAR_NAMES = (
    "alpha",
    "beta",
    "gamma",
    "delta",
    "elevation_gain",
    "elevation_loss",
    "lam",
    "phi",
)
#: Natural-scale bounds ``(lo, hi, scale)`` of the fitted parameters (``gamma``/``delta``
#: depend on the weighting: [`bounds`][cptmarl.fit.models.bounds]).
BOUNDS: dict[str, tuple[float, float, str]] = {
    "alpha": (0.05, 2.0, "linear"),
    "beta": (0.05, 2.0, "linear"),
    "lam": (0.1, 10.0, "log"),
    "phi": (1e-4, 1e3, "log"),
}
WEIGHT_BOUNDS = {
    "tk": (TK_MIN_GAMMA, 2.0, "linear"),
    "prelec": (0.05, 3.0, "linear"),
    "llo": (0.05, 3.0, "linear"),
    "prelec2": (0.05, 3.0, "linear"),
}
#: Elevations of the two-parameter weightings, on a log scale (1 is no elevation change).
ELEVATION_BOUNDS = (0.05, 20.0, "log")
#: Values that parameters the data cannot identify keep (TK92's medians), and starting values.
DEFAULTS = {**PUBLISHED, "phi": 1.0, "elevation_gain": 1.0, "elevation_loss": 1.0}
#: What each parameter is, for messages and reports.
MEANINGS = {
    "alpha": "curvature of gains",
    "beta": "curvature of losses",
    "lam": "loss aversion",
    "gamma": "weighting of gains",
    "delta": "weighting of losses",
    "elevation_gain": "elevation of the weighting of gains",
    "elevation_loss": "elevation of the weighting of losses",
    "phi": "choice sensitivity (logit)",
}


def bounds(name: str, weighting: str, utility_max: float = 2.0) -> tuple[float, float, str]:
    """``(lo, hi, scale)`` of a scalar parameter (``utility_max``: the upper bound of the
    utility exponents ``alpha`` and ``beta``)."""
    if name in ("gamma", "delta"):
        return WEIGHT_BOUNDS[weighting]
    if name in ("elevation_gain", "elevation_loss"):
        return ELEVATION_BOUNDS
    if name in ("alpha", "beta"):
        lo, _, scale = BOUNDS[name]
        return lo, utility_max, scale
    return BOUNDS[name]


def _to_unit(value: torch.Tensor, lo: float, hi: float, scale: str) -> torch.Tensor:
    if scale == "log":
        return (torch.log(value) - math.log(lo)) / (math.log(hi) - math.log(lo))
    return (value - lo) / (hi - lo)


def _from_unit(u: torch.Tensor, lo: float, hi: float, scale: str) -> torch.Tensor:
    if scale == "log":
        return torch.exp(math.log(lo) + (math.log(hi) - math.log(lo)) * u)
    return lo + (hi - lo) * u


@dataclass(frozen=True)
class ModelSpec:
    """A model to fit.

    Args:
        kind: ``"ce"`` or ``"choice"`` (choice adds ``phi``, the logit's sensitivity).
        model: ``"cpt"`` (alpha, beta, lam and the weighting free), ``"eu"`` (expected power
            utility: ``u(x) = sign(x)|x|^alpha``, ``beta`` tied to ``alpha``, ``lam = 1``, no
            weighting) or ``"ev"`` (expected value: nothing free but ``phi``).
        weighting: for ``cpt``: ``"tk"``, ``"prelec"``, ``"pwl"`` or ``"identity"``.
        pwl_segments: for ``pwl``: the number of linear pieces (knots at ``k / n``).
        fixed: parameters held at a value (``--fix``), e.g. ``{"lam": 2.25}``.
        ref: the reference point (outcomes ``>= ref`` are gains).
        utility_max: upper bound of ``alpha`` and ``beta`` (default 2; the CE likelihood uses
            4, since people's exponents exceed 1: Bruhin et al. 2010).
    """

    kind: str
    model: str = "cpt"
    weighting: str = "tk"
    pwl_segments: int = 4
    fixed: Mapping[str, float] = field(default_factory=dict)
    ref: float = 0.0
    utility_max: float = 2.0

    def __post_init__(self) -> None:
        if self.kind not in ("ce", "choice"):
            raise UserError(f"unknown kind {self.kind!r}; choose ce or choice")
        if self.model not in MODELS:
            raise UserError(f"unknown model {self.model!r}; choose one of {', '.join(MODELS)}")
        if self.weighting not in FIT_WEIGHTINGS:
            raise UserError(
                f"unknown weighting {self.weighting!r}; choose one of {', '.join(FIT_WEIGHTINGS)}"
            )
        if self.model != "cpt" and self.weighting not in ("tk", "identity"):
            raise UserError(f"--weighting {self.weighting} applies to --model cpt only")
        n = self.pwl_segments
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 20:
            raise UserError(f"--pwl-segments must be a whole number in 1..20, got {n!r}")
        if not math.isfinite(float(self.ref)):
            raise UserError(f"ref must be a finite number, got {self.ref!r}")
        if not (isinstance(self.utility_max, int | float) and 1.0 <= self.utility_max <= 10.0):
            raise UserError(f"utility_max must lie in [1, 10], got {self.utility_max!r}")
        roles = self._model_roles()
        for name, value in self.fixed.items():
            if name not in roles:
                raise UserError(
                    f"--fix {name}: unknown parameter; the {self.describe()} model of {self.kind} "
                    f"data has {', '.join(self.scalar_names)} (and ref, the reference point)"
                )
            role = roles[name]
            if role != "free":
                raise UserError(f"--fix {name}: the {self.describe()} model {role}")
            if not isinstance(value, int | float) or not math.isfinite(value):
                raise UserError(f"--fix {name}={value!r}: the value must be a finite number")
        # the fixed values must make valid CPT parameters (e.g. TK gamma >= 0.2792)
        trial = {k: v for k, v in self.fixed.items() if k != "phi"}
        if trial:
            kind = "identity" if self.is_pwl else self.cpt_weighting
            CPTParams(**{**DEFAULTS_CPT, **trial}, weighting=kind)
        if "phi" in self.fixed and not self.fixed["phi"] > 0:
            raise UserError(f"--fix phi={self.fixed['phi']!r}: phi must be > 0")

    # ------------------------------------------------------------------ structure
    @property
    def cpt_weighting(self) -> str:
        """The [`CPTParams`][cptmarl.cpt.CPTParams] weighting family the predictions use."""
        return "identity" if self.model != "cpt" else self.weighting

    @property
    def is_pwl(self) -> bool:
        return self.cpt_weighting == "pwl"

    def describe(self) -> str:
        """``"cpt (tk weighting)"``, ``"eu"``, ``"ev"``."""
        return f"cpt ({self.weighting} weighting)" if self.model == "cpt" else self.model

    def _model_roles(self) -> dict[str, str]:
        """Each scalar parameter's role before user fixes: ``"free"`` or a phrase saying why it
        is not (used in ``--fix`` messages)."""
        roles = {name: "free" for name in self.scalar_names}
        if self.model == "ev":
            for name in ("alpha", "beta", "lam"):
                roles[name] = "holds it at 1 (expected value)"
        if self.model == "eu":
            roles["beta"] = "ties beta to alpha (one power utility)"
            roles["lam"] = "holds lam at 1 (no loss aversion)"
        return roles

    @property
    def scalar_names(self) -> tuple[str, ...]:
        """The scalar parameters this model has (free or not)."""
        names = ["alpha", "beta", "lam"]
        if self.cpt_weighting in CURVED:
            names += ["gamma", "delta"]
        if self.cpt_weighting in TWO_PARAMETER:
            names += ["elevation_gain", "elevation_loss"]
        if self.kind == "choice":
            names.append("phi")
        return tuple(n for n in SCALAR_NAMES if n in names)

    def held(self) -> dict[str, float]:
        """Scalar parameters held at a value: the model's own (ev, eu) and ``--fix``."""
        out = {}
        if self.model == "ev":
            out.update(alpha=1.0, beta=1.0, lam=1.0)
        if self.model == "eu":
            out["lam"] = 1.0
        out.update({k: float(v) for k, v in self.fixed.items()})
        return out

    def free_scalars(self, extra_held: Mapping[str, float] | None = None) -> tuple[str, ...]:
        held = {**self.held(), **(extra_held or {})}
        tied = {"beta"} if self.model == "eu" else set()
        return tuple(n for n in self.scalar_names if n not in held and n not in tied)

    @property
    def knots(self) -> torch.Tensor:
        """pwl knot positions ``0, 1/n, ..., 1`` (``[n + 1]``)."""
        return torch.linspace(0.0, 1.0, self.pwl_segments + 1, dtype=F64)

    def knot_names(self) -> tuple[str, ...]:
        """Names of the free pwl knot values ``w+(t)``, ``w-(t)`` at the inner knots."""
        if not self.is_pwl:
            return ()
        inner = [f"{t:.3g}" for t in self.knots[1:-1].tolist()]
        return tuple(f"w+({t})" for t in inner) + tuple(f"w-({t})" for t in inner)

    def free_names(self, extra_held: Mapping[str, float] | None = None) -> tuple[str, ...]:
        """The natural parameters fitted, in ``z``'s column order."""
        return self.free_scalars(extra_held) + self.knot_names()

    # ------------------------------------------------------------------ z <-> natural
    def natural(
        self, z: torch.Tensor, extra_held: Mapping[str, float] | None = None
    ) -> dict[str, torch.Tensor]:
        """Natural parameters from the unconstrained ``z`` ``[..., k]`` (``[S, k]``, or
        ``[S, N, k]`` for one copy per row, see [`predict`][cptmarl.fit.models.predict]).

        Returns:
            Every scalar of ``scalar_names`` as ``[...]`` (held ones as constants, ``beta``
            of ``eu`` equal to ``alpha``), and for ``pwl`` the knot values ``"w+"``, ``"w-"``
            ``[..., n + 1]`` (0 first, 1 last).
        """
        held = {**self.held(), **(extra_held or {})}
        free = self.free_scalars(extra_held)
        lead = z.shape[:-1]
        out: dict[str, torch.Tensor] = {}
        for j, name in enumerate(free):
            lo, hi, scale = bounds(name, self.cpt_weighting, self.utility_max)
            out[name] = _from_unit(torch.sigmoid(z[..., j]), lo, hi, scale)
        for name in self.scalar_names:
            if name in held:
                out[name] = torch.full(lead, held[name], dtype=z.dtype)
        if self.model == "eu":
            out["beta"] = out["alpha"]
        if self.is_pwl:
            n = self.pwl_segments
            k0 = len(free)
            zero = torch.zeros(*lead, 1, dtype=z.dtype)
            for side, start in (("w+", k0), ("w-", k0 + n - 1)):
                logits = torch.cat([zero, z[..., start : start + n - 1]], dim=-1)
                steps = torch.softmax(logits, dim=-1)
                out[side] = torch.cat([zero, steps.cumsum(-1)], dim=-1)
        return out

    def to_z(
        self, values: Mapping[str, torch.Tensor], extra_held: Mapping[str, float] | None = None
    ) -> torch.Tensor:
        """The inverse of ``natural``: ``z`` ``[S, k]`` from natural values (each ``[S]``;
        pwl knots ``[S, n + 1]``), clamped just inside the bounds."""
        cols = []
        for name in self.free_scalars(extra_held):
            lo, hi, scale = bounds(name, self.cpt_weighting, self.utility_max)
            u = _to_unit(torch.as_tensor(values[name], dtype=F64), lo, hi, scale)
            u = u.clamp(1e-6, 1 - 1e-6)
            cols.append(torch.log(u) - torch.log1p(-u))
        if self.is_pwl:
            for side in ("w+", "w-"):
                c = torch.as_tensor(values[side], dtype=F64)
                steps = (c[:, 1:] - c[:, :-1]).clamp_min(1e-9)
                cols.extend((torch.log(steps[:, 1:]) - torch.log(steps[:, :1])).unbind(1))
        if not cols:
            s = len(next(iter(values.values()))) if values else 1
            return torch.zeros(s, 0, dtype=F64)
        return torch.stack(cols, dim=1)

    def flat(self, nat: Mapping[str, torch.Tensor], names: tuple[str, ...]) -> torch.Tensor:
        """``[S, len(names)]`` of natural values by name (pwl knots by their names)."""
        cols = []
        inner = self.knots[1:-1].tolist()
        for name in names:
            if name.startswith(("w+(", "w-(")):
                t = float(name[3:-1])
                k = min(range(len(inner)), key=lambda i: abs(inner[i] - t)) + 1
                cols.append(nat[name[:2]][:, k])
            else:
                cols.append(nat[name])
        return torch.stack(cols, dim=1) if cols else torch.zeros(0, 0, dtype=F64)

    # ------------------------------------------------------------------ CPT objects
    def cpt_params(self, nat: Mapping[str, torch.Tensor], trailing: int) -> CPTParams:
        """The [`CPTParams`][cptmarl.cpt.CPTParams] of the sets ``nat`` holds (each field
        ``[...]``), fields
        ``[...] + [1] * trailing`` (pwl: the knots are not in it; see
        ``lottery_values``)."""

        def shape(t: torch.Tensor) -> torch.Tensor:
            return t.reshape(*t.shape, *([1] * trailing))

        extra = {}
        if self.cpt_weighting in CURVED:
            extra = {"gamma": shape(nat["gamma"]), "delta": shape(nat["delta"])}
        if self.cpt_weighting in TWO_PARAMETER:
            extra.update(
                elevation_gain=shape(nat["elevation_gain"]),
                elevation_loss=shape(nat["elevation_loss"]),
            )
        weighting = "identity" if self.is_pwl else self.cpt_weighting
        return CPTParams(
            alpha=shape(nat["alpha"]),
            beta=shape(nat["beta"]),
            lam=shape(nat["lam"]),
            weighting=weighting,
            ref=float(self.ref),
            validate=False,
            **extra,
        )

    def pwl_list(self, knot_values: list[float]) -> tuple[float, ...]:
        """The ``L`` list (``cptmarl.cpt.params``) of the pwl weighting through
        ``(k / n, knot_values[k])``."""
        t = self.knots.tolist()
        slopes, intercepts = [], []
        for k in range(1, len(t)):
            s = (knot_values[k] - knot_values[k - 1]) / (t[k] - t[k - 1])
            slopes.append(s)
            intercepts.append(knot_values[k - 1] - s * t[k - 1])
        out: list[float] = []
        for s, i in zip(slopes, intercepts, strict=True):
            out += [s, i]
        return tuple(out + t[1:-1])

    def result_params(self, nat: Mapping[str, torch.Tensor], index: int = 0) -> CPTParams:
        """Set ``index`` as a validated, plain [`CPTParams`][cptmarl.cpt.CPTParams] (floats), for
        profiles."""
        vals = {k: float(nat[k][index]) for k in ("alpha", "beta", "lam")}
        extra: dict = {}
        if self.cpt_weighting in CURVED:
            extra = {"gamma": float(nat["gamma"][index]), "delta": float(nat["delta"][index])}
        if self.cpt_weighting in TWO_PARAMETER:
            extra.update(
                elevation_gain=float(nat["elevation_gain"][index]),
                elevation_loss=float(nat["elevation_loss"][index]),
            )
        if self.is_pwl:
            extra = {
                "pwl_gain": self.pwl_list(nat["w+"][index].tolist()),
                "pwl_loss": self.pwl_list(nat["w-"][index].tolist()),
            }
        return CPTParams(**vals, weighting=self.cpt_weighting, ref=float(self.ref), **extra)


#: The CPT fields other than those ``--fix`` sets, for checking fixed values.
DEFAULTS_CPT = {k: PUBLISHED[k] for k in ("alpha", "beta", "lam", "gamma", "delta")}


def _ramp(knots: list[float], k: int) -> tuple[float, ...]:
    """The pwl ``L`` list of ``clamp((p - t_{k-1}) / (t_k - t_{k-1}), 0, 1)`` (k = 1..n)."""
    out: list[float] = []
    for j in range(1, len(knots)):
        if j < k:
            out += [0.0, 0.0]
        elif j == k:
            width = knots[k] - knots[k - 1]
            out += [1.0 / width, -knots[k - 1] / width]
        else:
            out += [0.0, 1.0]
    return tuple(out + knots[1:-1])


def lottery_values(
    spec: ModelSpec,
    nat: Mapping[str, torch.Tensor],
    lotteries: Lotteries,
    *,
    per_row: bool = False,
) -> torch.Tensor:
    """Exact CPT values ``[S, N]`` of ``N`` lotteries under ``S`` parameter sets (``nat``
    fields ``[S]``). ``per_row``: the fields are ``[S, N]``, one copy of set ``s`` per row, so
    that one backward pass of the summed values gives every row's own derivatives (the
    Jacobian, see [`cptmarl.fit.fitting.jacobian`][cptmarl.fit.fitting.jacobian]).
    """
    params = spec.cpt_params(nat, trailing=1 if per_row else 2)
    x, q = lotteries.outcomes, lotteries.probs
    if not spec.is_pwl:
        return cpt_value_batched(x, q, params)
    ref = float(spec.ref)
    gains_only = torch.where(x >= ref, x, torch.full_like(x, ref))
    losses_only = torch.where(x < ref, x, torch.full_like(x, ref))
    knots = spec.knots.tolist()
    total = torch.zeros(())
    for k in range(1, len(knots)):
        ramp = _ramp(knots, k)
        p_k = params.replace(weighting="pwl", pwl_gain=ramp, pwl_loss=ramp, validate=False)
        step_gain = nat["w+"][..., k] - nat["w+"][..., k - 1]
        step_loss = nat["w-"][..., k] - nat["w-"][..., k - 1]
        if not per_row:
            step_gain, step_loss = step_gain.unsqueeze(1), step_loss.unsqueeze(1)
        total = (
            total
            + step_gain * cpt_value_batched(gains_only, q, p_k)
            + step_loss * cpt_value_batched(losses_only, q, p_k)
        )
    return total


def predict(
    spec: ModelSpec, nat: Mapping[str, torch.Tensor], data: FitData, *, per_row: bool = False
) -> torch.Tensor:
    """``[S, N]`` predictions: certainty equivalents (``ce``, money units) or the logit
    ``eta = phi * (V(B) - V(A))`` of choosing B (``choice``). ``per_row``: see
    ``lottery_values``."""
    v_a = lottery_values(spec, nat, data.a, per_row=per_row)
    if data.kind == "ce":
        return inverse_utility(v_a, spec.cpt_params(nat, trailing=0 if per_row else 1))
    v_b = lottery_values(spec, nat, data.b, per_row=per_row)
    phi = nat["phi"] if per_row else nat["phi"].unsqueeze(1)
    return phi * (v_b - v_a)


def observable(kind: str, prediction: torch.Tensor) -> torch.Tensor:
    """What is compared with the data: the CE itself, or ``P(B) = sigmoid(eta)``."""
    return prediction if kind == "ce" else torch.sigmoid(prediction)


def weighting_curves(
    spec: ModelSpec, nat: Mapping[str, torch.Tensor], p: torch.Tensor, index: int = 0
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(w+(p), w-(p))`` of set ``index`` at probabilities ``p`` (for figures)."""
    params = spec.result_params({k: v.detach() for k, v in nat.items()}, index)
    return weight_gain(p, params), weight_loss(p, params)


def tk_knots(spec: ModelSpec, g: torch.Tensor) -> torch.Tensor:
    """pwl knot values ``[S, n + 1]`` of TK curves with parameters ``g`` ``[S]`` (used to draw
    pwl truths for recovery and as a start)."""
    return tk_weight(spec.knots.unsqueeze(0), g.unsqueeze(1))
