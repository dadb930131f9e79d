"""CPT parameters: the utility's curvature and loss aversion, and the probability weighting.

A [`CPTParams`][cptmarl.cpt.CPTParams] holds ``alpha`` (curvature of gains), ``beta``
(curvature of losses), ``lam`` (loss aversion), ``gamma`` and ``delta`` (the weighting
parameters of gains and of losses), ``ref`` (the reference point: an outcome ``x`` is a gain
when ``x >= ref`` and is valued ``u(x - ref)``; default 0) and ``weighting``, the family of the
probability weighting function:

``"tk"``
    Tversky–Kahneman (1992): ``w(p) = p^g / (p^g + (1-p)^g)^(1/g)``; ``g = gamma`` for gains,
    ``g = delta`` for losses. Monotone only for ``g >= 0.2792`` (smaller values are rejected).
``"prelec"``
    Prelec (1998), one parameter: ``w(p) = exp(-(-ln p)^a)``; ``a = gamma`` / ``a = delta``.
``"llo"``
    Goldstein–Einhorn (1987), linear in log odds, two parameters per domain:
    ``w(p) = e p^g / (e p^g + (1-p)^g)``; curvature ``g = gamma`` (gains) / ``delta``
    (losses), elevation ``e = elevation_gain`` / ``elevation_loss`` (Bruhin et al.'s
    ``gamma+, delta+`` / ``gamma-, delta-``). Monotone for every ``g, e > 0``.
``"prelec2"``
    Prelec (1998), two parameters per domain: ``w(p) = exp(-e (-ln p)^g)``; curvature
    ``g = gamma`` / ``delta``, elevation ``e = elevation_gain`` / ``elevation_loss``.
``"identity"``
    ``w(p) = p`` (``gamma`` and ``delta`` are ignored).
``"pwl"``
    piecewise linear ``w_approx(L, p)``; ``pwl_gain`` and ``pwl_loss`` are lists in the format
    ``L = [s1, i1, s2, i2, ..., sn, in, bp1, ..., bp(n-1)]``: ``n`` segments, segment ``k`` is
    ``w(p) = s_k * p + i_k`` on ``[bp(k-1), bp(k))`` with ``bp0 = 0`` and ``bpn = 1`` (a point
    exactly on a breakpoint belongs to the segment on its right). ``gamma``/``delta`` ignored.

The elevations ``elevation_gain`` and ``elevation_loss`` (default 1) apply to ``"llo"`` and
``"prelec2"`` only; any other family rejects a value other than 1.

The numeric fields (``alpha, beta, lam, gamma, delta, ref, elevation_gain, elevation_loss``)
may each be a Python float or a torch tensor. Tensor fields let the learner make parameters
learnable and stack one parameter set per agent/seed: a field of shape ``[G, 1]`` broadcasts
against samples of shape ``[G, B]`` (see [`stack_params`][cptmarl.cpt.params.stack_params] and
[`cpt_estimate`][cptmarl.cpt.cpt_estimate]). Validation runs at construction (for tensors it
costs one device sync per field); pass ``validate=False`` to skip it when the values are valid
by construction (e.g. reparameterised learnable tensors in a hot loop)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import torch

from cptmarl.errors import UserError

#: Smallest Tversky–Kahneman parameter for which ``w`` is monotone (w' >= 0 on [0, 1]).
TK_MIN_GAMMA = 0.2792042470149142

#: The weighting families [`CPTParams`][cptmarl.cpt.CPTParams] accepts.
WEIGHTINGS = ("tk", "prelec", "identity", "pwl", "llo", "prelec2")

#: The two-parameter families (curvature ``gamma``/``delta`` and an elevation per domain).
TWO_PARAMETER = ("llo", "prelec2")

#: Slack allowed when checking that a piecewise-linear weighting starts at 0, ends at 1 and
#: never steps down at a breakpoint (published fits are rounded to about 8 digits).
PWL_TOL = 1e-6

Scalar = float | torch.Tensor

#: The numeric fields (each a float or a tensor), in declaration order.
NUMERIC_FIELDS = (
    "alpha",
    "beta",
    "lam",
    "gamma",
    "delta",
    "ref",
    "elevation_gain",
    "elevation_loss",
)
#: The elevations of the two-parameter weightings.
ELEVATION_FIELDS = ("elevation_gain", "elevation_loss")


def _is_tensor(x: Any) -> bool:
    return isinstance(x, torch.Tensor)


def _check_positive(name: str, value: Any) -> None:
    """Check that a float or tensor parameter is finite and > 0 (a tensor: every element)."""
    if _is_tensor(value):
        if not torch.is_floating_point(value):
            raise UserError(f"{name} must be a floating-point tensor, got dtype {value.dtype}")
        v = value.detach()
        if v.numel() == 0:
            raise UserError(f"{name} is an empty tensor")
        bad = ~torch.isfinite(v) | (v <= 0)
        if bool(bad.any()):
            first = v[bad].flatten()[0].item()
            raise UserError(f"{name} must be finite and > 0, got {first!r} (in a tensor)")
        return
    try:
        f = float(value)
    except (TypeError, ValueError):
        raise UserError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(f) or f <= 0:
        raise UserError(f"{name} must be finite and > 0, got {f!r}")


def _check_finite(name: str, value: Any) -> None:
    """Check that a float or tensor parameter is finite (any sign; a tensor: every element)."""
    if _is_tensor(value):
        if not torch.is_floating_point(value):
            raise UserError(f"{name} must be a floating-point tensor, got dtype {value.dtype}")
        v = value.detach()
        if v.numel() == 0:
            raise UserError(f"{name} is an empty tensor")
        bad = ~torch.isfinite(v)
        if bool(bad.any()):
            first = v[bad].flatten()[0].item()
            raise UserError(f"{name} must be finite, got {first!r} (in a tensor)")
    elif not math.isfinite(float(value)):
        raise UserError(f"{name} must be finite, got {float(value)!r}")


def _check_tk(name: str, value: Any) -> None:
    """Reject Tversky–Kahneman parameters below the monotonicity threshold."""
    if _is_tensor(value):
        v = value.detach()
        bad = v < TK_MIN_GAMMA
        if bool(bad.any()):
            first = v[bad].flatten()[0].item()
            raise UserError(_tk_message(name, first) + " (in a tensor)")
    elif float(value) < TK_MIN_GAMMA:
        raise UserError(_tk_message(name, float(value)))


def _tk_message(name: str, value: float) -> str:
    return (
        f"{name}={value:g} is below 0.2792: the Tversky-Kahneman weighting is not monotone "
        f"there (it needs {name} >= {TK_MIN_GAMMA:.10f})"
    )


def _check_pwl(name: str, L: Any) -> tuple[float, ...]:
    """Validate a piecewise-linear weighting list and return it as a tuple of floats."""
    if L is None:
        raise UserError(f'weighting="pwl" needs {name} (a list [s1, i1, ..., sn, in, bp1, ...])')
    if _is_tensor(L):
        L = L.detach().flatten().tolist()
    try:
        vals = tuple(float(v) for v in L)
    except (TypeError, ValueError):
        raise UserError(f"{name} must be a list of numbers, got {L!r}") from None
    if len(vals) < 2 or (len(vals) + 1) % 3 != 0:
        raise UserError(
            f"{name} must have 3n-1 entries (n slopes, n intercepts, n-1 breakpoints), "
            f"got {len(vals)}"
        )
    if not all(math.isfinite(v) for v in vals):
        raise UserError(f"{name} has a non-finite entry: {list(vals)}")
    n = (len(vals) + 1) // 3
    slopes, intercepts, bps = vals[0 : 2 * n : 2], vals[1 : 2 * n : 2], vals[2 * n :]
    if any(s < 0 for s in slopes):
        raise UserError(f"{name}: slopes must be >= 0 for a monotone weighting, got {slopes}")
    edges = (0.0, *bps, 1.0)
    if any(b <= a for a, b in zip(edges[:-1], edges[1:], strict=True)):
        raise UserError(f"{name}: breakpoints must increase strictly inside (0, 1), got {bps}")
    if abs(intercepts[0]) > PWL_TOL:
        raise UserError(f"{name}: w(0) = {intercepts[0]!r}, must be 0")
    if abs(slopes[-1] + intercepts[-1] - 1.0) > PWL_TOL:
        raise UserError(f"{name}: w(1) = {slopes[-1] + intercepts[-1]!r}, must be 1")
    for k, bp in enumerate(bps):
        left = slopes[k] * bp + intercepts[k]
        right = slopes[k + 1] * bp + intercepts[k + 1]
        if right < left - PWL_TOL:
            raise UserError(f"{name}: w steps down at breakpoint {bp!r} ({left!r} -> {right!r})")
    return vals


@dataclass(frozen=True, eq=False)
class CPTParams:
    """Parameters of a CPT agent (utility and probability weighting); immutable.

    Args:
        alpha: curvature of gains, ``u(x) = x^alpha`` for ``x >= 0``; > 0.
        beta: curvature of losses, ``u(x) = -lam * (-x)^beta`` for ``x < 0``; > 0.
        lam: loss aversion ``lambda``; > 0.
        gamma: weighting parameter (curvature) of gains (``w+``); TK: >= 0.2792, the others:
            > 0.
        delta: weighting parameter (curvature) of losses (``w-``); same ranges as ``gamma``.
        weighting: ``"tk"``, ``"prelec"``, ``"identity"``, ``"pwl"``, ``"llo"`` or
            ``"prelec2"``.
        pwl_gain, pwl_loss: for ``"pwl"`` only, the ``L`` lists of ``w+`` and ``w-``.
        ref: reference point (any finite number, default 0): outcomes ``x >= ref`` are gains,
            the others losses, and ``x`` is valued ``u(x - ref)``.
        elevation_gain, elevation_loss: elevation of ``w+`` / ``w-`` for ``"llo"`` and
            ``"prelec2"`` (> 0, default 1); must stay 1 for the other families.
        validate: check the values (default); ``False`` skips the checks (and their syncs).

    Raises:
        UserError: (a ``ValueError``) naming the offending parameter and value.
    """

    alpha: Scalar
    beta: Scalar
    lam: Scalar
    gamma: Scalar = 1.0
    delta: Scalar = 1.0
    weighting: str = "tk"
    pwl_gain: tuple[float, ...] | None = None
    pwl_loss: tuple[float, ...] | None = None
    ref: Scalar = 0.0
    elevation_gain: Scalar = 1.0
    elevation_loss: Scalar = 1.0
    validate: bool = field(default=True, repr=False)

    def __post_init__(self) -> None:
        if self.weighting not in WEIGHTINGS:
            raise UserError(
                f"unknown weighting {self.weighting!r}; choose one of {', '.join(WEIGHTINGS)}"
            )
        # Python numbers become floats (ints, numpy scalars); tensors stay tensors.
        for name in NUMERIC_FIELDS:
            v = getattr(self, name)
            if not _is_tensor(v):
                try:
                    object.__setattr__(self, name, float(v))
                except (TypeError, ValueError):
                    raise UserError(f"{name} must be a number, got {v!r}") from None
        if self.weighting == "pwl":
            object.__setattr__(self, "pwl_gain", _check_pwl("pwl_gain", self.pwl_gain))
            object.__setattr__(self, "pwl_loss", _check_pwl("pwl_loss", self.pwl_loss))
        elif self.pwl_gain is not None or self.pwl_loss is not None:
            raise UserError(
                f'pwl_gain/pwl_loss only apply to weighting="pwl", not {self.weighting!r}'
            )
        if not self.validate:
            return
        for name in ("alpha", "beta", "lam"):
            _check_positive(name, getattr(self, name))
        _check_finite("ref", self.ref)
        if self.weighting in TWO_PARAMETER:
            for name in ELEVATION_FIELDS:
                _check_positive(name, getattr(self, name))
        else:
            for name in ELEVATION_FIELDS:
                v = getattr(self, name)
                if _is_tensor(v) or v != 1.0:
                    raise UserError(
                        f"{name} applies to weighting llo or prelec2 only, not "
                        f"{self.weighting!r} (got {name}={v!r})"
                    )
        if self.weighting in ("tk", "prelec", *TWO_PARAMETER):
            for name in ("gamma", "delta"):
                _check_positive(name, getattr(self, name))
                if self.weighting == "tk":
                    _check_tk(name, getattr(self, name))

    # ----------------------------------------------------------------------------- presets
    @classmethod
    def tk92(cls) -> CPTParams:
        """Tversky & Kahneman (1992) medians: 0.88, 0.88, 2.25, 0.61, 0.69, TK weighting, ref 0
        (``CPTParams.tk92().replace(ref=10.0)`` moves the reference point)."""
        return cls(0.88, 0.88, 2.25, 0.61, 0.69, weighting="tk")

    @classmethod
    def risk_neutral(cls) -> CPTParams:
        """Identity utility and weighting: the CPT value is the expected value."""
        return cls(1.0, 1.0, 1.0, 1.0, 1.0, weighting="identity")

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> CPTParams:
        """Build from a mapping: either this class's field names, or the reference-file format
        ``{"alpha", "beta", "lambda", "w_plus": {"kind", "gamma"|"a"|"L", "elevation"},
        "w_minus": {...}}``
        (with an optional ``"ref"``, default 0)."""
        if "w_plus" not in d and "w_minus" not in d:
            known = {f.name for f in dataclasses.fields(cls)}
            extra = set(d) - known - {"name"}
            if extra:
                raise UserError(f"unknown CPT parameter(s): {', '.join(sorted(extra))}")
            return cls(**{k: v for k, v in d.items() if k != "name"})
        wp, wm = d.get("w_plus") or {}, d.get("w_minus") or {}
        kind = wp.get("kind", "tk")
        if wm.get("kind", "tk") != kind:
            raise UserError(
                f"w_plus and w_minus must use the same weighting kind, got {kind!r} and "
                f"{wm.get('kind')!r}"
            )

        def par(w: Mapping[str, Any]) -> float:
            return float(w.get("gamma", w.get("a", 1.0)))

        curved = kind in ("tk", "prelec", *TWO_PARAMETER)
        two = kind in TWO_PARAMETER
        return cls(
            alpha=d["alpha"],
            beta=d["beta"],
            lam=d.get("lambda", d.get("lam")),
            gamma=par(wp) if curved else 1.0,
            delta=par(wm) if curved else 1.0,
            elevation_gain=float(wp.get("elevation", 1.0)) if two else 1.0,
            elevation_loss=float(wm.get("elevation", 1.0)) if two else 1.0,
            weighting=kind,
            pwl_gain=wp.get("L") if kind == "pwl" else None,
            pwl_loss=wm.get("L") if kind == "pwl" else None,
            ref=d.get("ref", 0.0),
        )

    # ----------------------------------------------------------------------------- helpers
    def to_dict(self) -> dict[str, Any]:
        """Plain dict of the fields (tensors converted with ``tolist()``)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            if f.name == "validate":
                continue
            v = getattr(self, f.name)
            out[f.name] = v.detach().tolist() if _is_tensor(v) else v
        return out

    def replace(self, **changes: Any) -> CPTParams:
        """A copy with some fields changed (validated again unless ``validate=False``)."""
        return dataclasses.replace(self, **changes)

    def to(self, *args: Any, **kwargs: Any) -> CPTParams:
        """Move/cast the tensor fields (``Tensor.to`` arguments); float fields are kept."""
        changes = {
            name: getattr(self, name).to(*args, **kwargs)
            for name in NUMERIC_FIELDS
            if _is_tensor(getattr(self, name))
        }
        return dataclasses.replace(self, validate=False, **changes)

    @property
    def is_scalar(self) -> bool:
        """True when every field holds one value (floats, or tensors with one element)."""
        return all(
            not _is_tensor(v) or v.numel() == 1 for v in (getattr(self, n) for n in NUMERIC_FIELDS)
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, CPTParams):
            return NotImplemented
        for f in dataclasses.fields(self):
            if f.name == "validate":
                continue
            a, b = getattr(self, f.name), getattr(other, f.name)
            if _is_tensor(a) or _is_tensor(b):
                if not (_is_tensor(a) and _is_tensor(b) and a.shape == b.shape):
                    return False
                if not torch.equal(a.detach(), b.detach()):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None  # type: ignore[assignment]


#: Named parameter sets (fresh objects are cheap; these are shared and immutable).
PRESETS: dict[str, CPTParams] = {
    "tk92": CPTParams.tk92(),
    "neutral": CPTParams.risk_neutral(),
}


def get_preset(name: str) -> CPTParams:
    """Look up a preset by name; a ``UserError`` lists the known
    names otherwise."""
    try:
        return PRESETS[name]
    except KeyError:
        known = ", ".join(PRESETS)
        raise UserError(f"unknown CPT preset {name!r}; choose one of {known}") from None


def stack_params(
    params: Sequence[CPTParams],
    *,
    trailing_dims: int = 1,
    dtype: torch.dtype | None = None,
    device: torch.device | str | None = None,
) -> CPTParams:
    """Stack ``G`` parameter sets into one whose fields are tensors of shape ``[G, 1]``.

    Args:
        params: ``G`` [`CPTParams`][cptmarl.cpt.CPTParams] with the same ``weighting`` (and, for
            ``"pwl"``, the
            same lists). Their fields may be floats or one-element tensors (gradients flow).
        trailing_dims: number of size-1 dims appended after ``G`` (default 1: ``[G, 1]``
            broadcasts against samples ``[G, B]``; use 2 for samples ``[G, A, B]`` and so on).
        dtype: tensor dtype (default: ``torch.get_default_dtype()``).
        device: tensor device.

    Returns:
        A [`CPTParams`][cptmarl.cpt.CPTParams] with tensor fields of shape ``[G] + [1] *
        trailing_dims``; ``ref``
        stays the float 0.0 when every set's ``ref`` is the float 0.0 (nothing to shift).
    """
    if len(params) == 0:
        raise UserError("stack_params needs at least one CPTParams")
    kinds = {p.weighting for p in params}
    if len(kinds) != 1:
        raise UserError(f"cannot stack different weighting kinds: {sorted(kinds)}")
    first = params[0]
    if first.weighting == "pwl" and any(
        p.pwl_gain != first.pwl_gain or p.pwl_loss != first.pwl_loss for p in params
    ):
        raise UserError('stack_params needs identical pwl_gain/pwl_loss lists for "pwl"')
    if not all(p.is_scalar for p in params):
        raise UserError("stack_params needs parameter sets whose fields each hold one value")
    dtype = dtype or torch.get_default_dtype()
    shape = (len(params),) + (1,) * trailing_dims

    def col(name: str) -> torch.Tensor:
        vals = [
            getattr(p, name).reshape(()).to(dtype=dtype, device=device)
            if _is_tensor(getattr(p, name))
            else torch.tensor(getattr(p, name), dtype=dtype, device=device)
            for p in params
        ]
        return torch.stack(vals).reshape(shape)

    return CPTParams(
        alpha=col("alpha"),
        beta=col("beta"),
        lam=col("lam"),
        gamma=col("gamma"),
        delta=col("delta"),
        # every ref a float 0: keep the float (the estimator's fast path skips the shift)
        ref=0.0 if all(not _is_tensor(p.ref) and p.ref == 0.0 for p in params) else col("ref"),
        # elevations stay floats for the one-parameter families (they must be 1 there)
        **(
            {name: col(name) for name in ELEVATION_FIELDS}
            if first.weighting in TWO_PARAMETER
            else {}
        ),
        weighting=first.weighting,
        pwl_gain=first.pwl_gain,
        pwl_loss=first.pwl_loss,
        validate=False,
    )
