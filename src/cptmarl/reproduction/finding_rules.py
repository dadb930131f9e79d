"""What a finding is: its pre-registered parts, the rule of each, and its evaluated verdict.

The findings themselves (which runs, which statistic, which rule) are defined in
[`cptmarl.reproduction.findings`][]; their statistics in
[`finding_metrics`][cptmarl.reproduction.finding_metrics].
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from cptmarl.reproduction import stats
from cptmarl.reproduction.stats import Estimate, RunData

NOT_RUN = "not run"


@dataclass
class Part:
    label: str
    statistic: str
    rule: str
    estimate: Estimate
    verdict: str

    def to_dict(self) -> dict:
        return {
            "label": self.label,
            "statistic": self.statistic,
            "rule": self.rule,
            "verdict": self.verdict,
            **self.estimate.to_dict(),
        }


@dataclass
class FindingResult:
    id: str
    claim: str
    figure: str
    verdict: str
    parts: list[Part] = field(default_factory=list)
    details: str = ""
    missing: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {
            "id": self.id,
            "claim": self.claim,
            "figure": self.figure,
            "verdict": self.verdict,
            "parts": [p.to_dict() for p in self.parts],
            "details": self.details,
            "missing": self.missing,
        }


@dataclass(frozen=True)
class Finding:
    id: str
    claim: str
    figure: str
    presets: tuple[str, ...]
    #: (label, statistic, rule) for each part — the pre-registered definition.
    definition: tuple[tuple[str, str, str], ...]
    compute: Callable[[dict[str, RunData]], tuple[list[Estimate], str]]
    #: one verdict function per part, applied to that part's estimate
    decide: tuple[Callable[[Estimate], str], ...]

    def evaluate(self, runs: dict[str, RunData]) -> FindingResult:
        missing = [p for p in self.presets if p not in runs]
        if missing:
            return FindingResult(self.id, self.claim, self.figure, NOT_RUN, missing=missing)
        try:
            estimates, details = self.compute(runs)
        except KeyError as exc:  # a metric or file the runs do not have: say so, do not guess
            reason = exc.args[0] if exc.args else str(exc)
            return FindingResult(self.id, self.claim, self.figure, NOT_RUN, missing=[str(reason)])
        parts = [
            Part(label, stat, rule, est, dec(est))
            for (label, stat, rule), est, dec in zip(
                self.definition, estimates, self.decide, strict=True
            )
        ]
        verdict = stats.combine([p.verdict for p in parts])
        return FindingResult(self.id, self.claim, self.figure, verdict, parts, details)
