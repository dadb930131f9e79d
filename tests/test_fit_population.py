"""Populations of people: the per-subject error model (Bruhin et al. 2010), per-subject fits,
finite mixtures, the bruhin2010 reader and the command line.

Synthetic data are simulated here from known parameters with the exact CPT certainty
equivalents of ``cptmarl.cpt`` (tested against mpmath elsewhere) plus normal noise of sd
``sigma_i * (z_max - z_min)``. The authors' files are read from ``../shared/data/bruhin2010``
(relative to the repository) when present; those tests skip otherwise.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import torch

from cptmarl.cli import main
from cptmarl.cpt import CPTParams, certainty_equivalent
from cptmarl.errors import UserError
from cptmarl.fit import ModelSpec, load_fit_params
from cptmarl.fit.data import FitData, _ids, _pad
from cptmarl.fit.likelihood import error_groups, profile_nll
from cptmarl.fit.likelihood_fit import fit_likelihood
from cptmarl.fit.mixture import fit_mixture
from cptmarl.fit.subjects import fit_subjects
from cptmarl.fit.where import select_where

F64 = torch.float64
BRUHIN = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "bruhin2010"
needs_bruhin = pytest.mark.skipif(
    not (BRUHIN / "ch06_data.csv").is_file(), reason="Bruhin et al.'s files are not here"
)
NAMES = ("alpha", "beta", "gamma", "delta", "elevation_gain", "elevation_loss")


def _design() -> list[tuple[list[float], list[float]]]:
    """Two-outcome lotteries like Bruhin et al.'s: gains and their mirror losses."""
    out = []
    for hi, lo in ((40.0, 10.0), (50.0, 0.0), (100.0, 20.0), (150.0, 50.0)):
        for p in (0.1, 0.25, 0.5, 0.75, 0.9):
            out.append(([hi, lo], [p, 1 - p]))
            out.append(([-hi, -lo], [p, 1 - p]))
    return out


def _simulate(types: list[CPTParams], per_type: list[int], seed: int, sigma=(0.02, 0.04)):
    """CE data of ``sum(per_type)`` subjects, ``per_type[t]`` of type ``t`` (exactly), each
    answering every lottery of the design with its own sigma per domain."""
    gen = torch.Generator().manual_seed(seed)
    design = _design()
    rows, observed, subjects = [], [], []
    subject = 0
    for params, count in zip(types, per_type, strict=True):
        ces = [certainty_equivalent(x, q, params) for x, q in design]
        for _ in range(count):
            s = sigma[0] + (sigma[1] - sigma[0]) * torch.rand(2, generator=gen, dtype=F64)
            for (x, q), ce in zip(design, ces, strict=True):
                lo, hi = min(x), max(x)
                sd = float(s[0] if hi > 0 else s[1]) * (hi - lo)
                value = ce + sd * float(torch.randn((), generator=gen, dtype=F64))
                rows.append((x, q))
                observed.append(min(max(value, lo), hi))  # (sigmas this small: about 1e-4 clamped)
                subjects.append(f"s{subject}")
            subject += 1
    n = len(rows)
    return FitData(
        kind="ce",
        source="synthetic",
        a=_pad(rows),
        b=None,
        observed=torch.tensor(observed, dtype=F64),
        trials=torch.ones(n, dtype=F64),
        problem=_ids([f"{x}|{q}" for x, q in rows]),
        subject=_ids(subjects),
        inputs={"subject": subjects},
    )


def _llo(alpha, beta, g, d, eg, el) -> CPTParams:
    return CPTParams(alpha, beta, 1.0, g, d, weighting="llo", elevation_gain=eg, elevation_loss=el)


SPEC = ModelSpec(kind="ce", weighting="llo", utility_max=4.0)
EU_TYPE = _llo(1.0, 1.0, 0.95, 0.95, 1.0, 1.0)
INVERSE_S = _llo(0.9, 1.1, 0.45, 0.5, 0.85, 1.1)


def test_profile_nll_is_the_normal_likelihood_at_the_best_sigmas():
    """The profiled objective equals -sum log N(ce; CE, (sigma range)^2) computed directly at
    sigma^2 = the group's mean squared scaled residual, and moving any sigma lowers it."""
    data = _simulate([INVERSE_S], [3], seed=1)
    groups = error_groups(data)
    pred = torch.tensor(
        [
            certainty_equivalent(*r, INVERSE_S)
            for r in zip(data.a.outcomes, data.a.probs, strict=True)
        ],
        dtype=F64,
    ).unsqueeze(0)
    nll, var = profile_nll(pred, data.observed, groups, torch.ones(1, len(data), dtype=F64))
    sd = var[0, groups.group].sqrt() * groups.scale
    direct = -torch.distributions.Normal(pred[0], sd).log_prob(data.observed).sum()
    assert float(nll[0]) == pytest.approx(float(direct), rel=1e-12)
    for factor in (0.9, 1.1):
        moved = -torch.distributions.Normal(pred[0], sd * factor).log_prob(data.observed).sum()
        assert float(moved) > float(direct)


def test_likelihood_fit_recovers_known_parameters_within_its_intervals():
    """60 subjects of one type: every parameter within 4.5 asymptotic SEs of the truth, and
    within its bootstrap (over subjects, 30 resamples) interval widened by 3/4 of its width.
    Measured over data seeds 0-4: the largest |error| / SE of the six parameters was 3.35,
    and the truth fell outside the plain interval by at most 0.39 of its width."""
    data = _simulate([INVERSE_S], [60], seed=3)
    result = fit_likelihood(data, SPEC, starts=2, bootstrap=30, seed=0)
    assert set(result.names) == set(NAMES)  # lam cancels within a domain: held
    assert "lam" in result.identifiability.not_identified
    se = result.identifiability.standard_errors
    for name in NAMES:
        truth = getattr(INVERSE_S, name)
        assert abs(result.estimates[name] - truth) < 4.5 * se[name], (name, result.estimates)
        lo, hi = result.ci95[name]
        assert lo - 0.75 * (hi - lo) <= truth <= hi + 0.75 * (hi - lo), (name, lo, hi, truth)
    assert result.metrics["starts_at_best"] == 2
    assert 0.02 < result.metrics["sigma_median"]["gains"] < 0.04  # drawn from U(0.02, 0.04)


def test_mixture_recovers_two_types_shares_and_parameters():
    """50 inverse-S and 30 EU-like subjects: the shares within 0.05 of 0.625 / 0.375, every
    type parameter within its bootstrap 95% interval (20 resamples of subjects) widened by
    3/4 of its width, and each subject classified to its own type. Measured over data seeds
    7-11: shares 0.625 / 0.375 each time, every subject classified right, all 4 restarts at
    the best, and the truth outside the plain interval by at most 0.44 of its width."""
    data = _simulate([INVERSE_S, EU_TYPE], [50, 30], seed=7)
    mix = fit_mixture(data, SPEC, 2, restarts=4, seed=0, bootstrap=20)
    assert mix.shares.tolist() == pytest.approx([50 / 80, 30 / 80], abs=0.05)
    for t, truth in enumerate((INVERSE_S, EU_TYPE)):
        for name in NAMES:
            lo, hi = mix.ci95[name][t]
            pad = 0.75 * (hi - lo)
            assert lo - pad <= getattr(truth, name) <= hi + pad, (t, name, lo, hi)
    modal = mix.posterior.argmax(1)
    assert modal[:50].eq(0).all() and modal[50:].eq(1).all()
    assert mix.restarts_at_best >= 1
    assert mix.bic < mix.single.metrics["bic"]  # two types beat one
    assert mix.nec is not None and mix.nec < 1


def test_per_subject_fits_cover_the_truth_and_flag_what_they_cannot_identify():
    """40 subjects of one type, the last without loss rows: the 39 others are identified and
    their Wald intervals cover the truth in at least 80% of (subject, parameter) pairs
    (measured on data seeds 0-2: 88%, 92% and 94%, a little under the nominal 95%: each
    sigma is estimated from 20 rows); the last is flagged, not dropped; a subject with fewer
    rows than parameters is a one-line error naming it."""
    data = _simulate([INVERSE_S], [40], seed=1)
    keep = [i for i in range(len(data)) if not (i // 40 == 39 and data.a.outcomes[i].max() <= 0)]
    data = data.subset(torch.tensor(keep))
    fits = fit_subjects(data, SPEC, starts=2)
    assert len(fits.labels) == 40 and fits.labels[-1] == "s39"
    assert fits.identified[:39] == [True] * 39
    assert "no losses rows" in fits.flags[39]
    truth = torch.tensor([getattr(INVERSE_S, n) for n in fits.names], dtype=F64)
    inside = (fits.ci95[:39, :, 0] <= truth) & (truth <= fits.ci95[:39, :, 1])
    assert float(inside.double().mean()) >= 0.8
    median = fits.estimates[:39].median(0).values
    assert median.tolist() == pytest.approx(truth.tolist(), abs=0.06)
    few = data.subset(torch.tensor([i for i in range(len(data)) if i < 39 * 40 or i % 40 < 5]))
    with pytest.raises(UserError, match=r"subject 's39' has 5 rows but 7 parameters"):
        fit_subjects(few, SPEC)


def test_bad_input_is_one_line():
    data = _simulate([INVERSE_S], [3], seed=2)
    bad = FitData(**{**data.__dict__, "observed": data.observed.clone()})
    bad.observed[7] = 1000.0
    with pytest.raises(UserError, match=r"row 8 of synthetic: CE 1000 lies outside its lottery"):
        fit_likelihood(bad, SPEC)
    with pytest.raises(UserError, match=r"--mixture 4: more types than subjects \(3 in"):
        fit_mixture(data, SPEC, 4)
    no_ids = FitData(**{**data.__dict__, "subject": None})
    with pytest.raises(UserError, match="needs subject ids"):
        fit_likelihood(no_ids, SPEC)
    with pytest.raises(UserError, match="no column 'female'"):
        select_where(data, "female==0")
    with pytest.raises(UserError, match="write COLUMN==VALUE"):
        select_where(data, "subject=s1")


def _write_csv(tmp_path: Path, data: FitData) -> Path:
    path = tmp_path / "ces.csv"
    lines = ["subject,outcomes,probs,ce"]
    for i in range(len(data)):
        x = ";".join(f"{v:g}" for v in data.a.outcomes[i].tolist())
        q = ";".join(f"{v:.10g}" for v in data.a.probs[i].tolist())
        lines.append(f"{data.inputs['subject'][i]},{x},{q},{float(data.observed[i]):.10g}")
    path.write_text("\n".join(lines) + "\n")
    return path


def test_cli_mixture_and_per_subject_end_to_end(tmp_path, capsys):
    data = _simulate([INVERSE_S, EU_TYPE], [12, 8], seed=11)
    csv_path = _write_csv(tmp_path, data)
    out = tmp_path / "mix"
    argv = ["fit", "--data", str(csv_path), "--weighting", "llo", "--errors", "per-subject"]
    argv += ["--starts", "1"]
    assert (
        main([*argv, "--mixture", "2", "--restarts", "3", "--bootstrap", "0", "--out", str(out)])
        == 0
    )
    text = capsys.readouterr().out
    assert "2-type mixture on 800 CEs of 20 subjects" in text and "of 3 reached the best" in text
    record = json.loads((out / "params.json").read_text())
    assert record["params"]["weighting"] == "llo"
    assert sum(t["share"] for t in record["types"]) == pytest.approx(1.0)
    assert set(record["types"][0]["params"]) >= set(NAMES)
    assert load_fit_params(out / "params.json").weighting == "llo"
    types_csv = (out / "types.csv").read_text().splitlines()
    assert types_csv[0].startswith("subject,p_type1,p_type2,type")
    assert len(types_csv) == 21
    assert (out / "types.png").read_bytes()[:4] == b"\x89PNG"
    out2 = tmp_path / "subjects"
    assert main([*argv, "--per-subject", "--bootstrap", "0", "--quiet", "--out", str(out2)]) == 0
    header = (out2 / "subjects.csv").read_text().splitlines()[0]
    assert header.startswith("subject,rows,alpha,alpha_lo,alpha_hi")
    assert header.endswith("log_likelihood,identified,flags")


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--mixture", "2"], "--mixture needs --errors per-subject"),
        (["--errors", "per-subject", "--mixture", "30"], "more types than subjects"),
        (["--errors", "per-subject", "--per-subject", "--mixture", "2"], "one at a time"),
        (["--errors", "per-subject", "--weighting", "pwl"], "takes --weighting tk, prelec, llo"),
        (["--where", "sex==1"], "no column 'sex'"),
    ],
)
def test_cli_population_mistakes_are_one_line(tmp_path, capsys, extra, message):
    data = _simulate([INVERSE_S], [3], seed=2)
    csv_path = _write_csv(tmp_path, data)
    code = main(["fit", "--data", str(csv_path), "--out", str(tmp_path / "o"), *extra])
    err = capsys.readouterr().err.strip()
    assert code != 0 and message in err and "\n" not in err, err
    assert not (tmp_path / "o").exists()


@needs_bruhin
def test_bruhin_reader_pools_the_folder_with_distinct_subjects():
    from cptmarl.fit.bruhin import read_bruhin2010

    pooled = read_bruhin2010(BRUHIN)
    assert len(pooled) == 17_800
    assert int(pooled.subject.max()) + 1 == 448  # ids repeat across files, labels do not
    men = select_where(pooled, "female==0")
    assert (len(men), len(set(men.inputs["subject"]))) == (9874, 246)
    assert error_groups(men).n_subjects == 246


@needs_bruhin
def test_single_type_fit_reproduces_the_authors_estimates_zurich_2006():
    """The authors' supplement gives their C=1 estimates (``ch06_startval_model1cl.csv``,
    kept in armoutihansen/EETML): alpha 0.91632, beta 1.09339, gamma+ 0.51887, gamma-
    0.57859, delta+ 0.88595, delta- 1.03863. Maximum likelihood here agrees to 1e-3."""
    from cptmarl.fit.bruhin import read_bruhin2010

    result = fit_likelihood(read_bruhin2010(BRUHIN / "ch06_data.csv"), SPEC, starts=2)
    published = dict(
        alpha=0.91632, beta=1.09339, gamma=0.51887, delta=0.57859,
        elevation_gain=0.88595, elevation_loss=1.03863,
    )  # fmt: skip
    for name, value in published.items():
        assert result.estimates[name] == pytest.approx(value, abs=1e-3), name
    assert math.isfinite(result.metrics["log_likelihood"])


#: The authors' three-type mixtures on the pooled experiments (their supplement,
#: ``supplementary.pdf``, Tables 3 and 4, kept in armoutihansen/EETML at e2982ed): per type
#: (share, alpha, beta, gamma+, gamma-, delta+, delta-), bootstrap sds 0.01-0.3.
PUBLISHED_MIXTURES = {
    "female==0": [  # men: CPT-II, CPT-I, EUT
        (0.485, 0.988, 1.066, 0.505, 0.543, 0.993, 0.956),
        (0.333, 0.925, 1.280, 0.260, 0.285, 0.896, 0.963),
        (0.182, 0.981, 1.018, 0.963, 0.970, 0.908, 1.078),
    ],
    "female==1": [  # women: CPT-II, CPT-I, EUT
        (0.391, 0.914, 1.296, 0.281, 0.312, 0.686, 1.264),
        (0.369, 0.967, 1.186, 0.317, 0.327, 1.153, 0.748),
        (0.240, 0.936, 1.159, 0.780, 0.714, 0.925, 0.960),
    ],
}


@pytest.mark.slow
@needs_bruhin
@pytest.mark.parametrize("where", list(PUBLISHED_MIXTURES))
def test_three_type_mixture_reproduces_the_authors_tables(where):
    """EM from 10 random starts finds the authors' three types of men and of women: every
    share and parameter within 0.005 of their Tables 3-4 (their bootstrap sds are 0.014-0.3).
    About 12 s each on one core."""
    from cptmarl.fit.bruhin import read_bruhin2010

    data = select_where(read_bruhin2010(BRUHIN), where)
    result = fit_mixture(data, SPEC, 3, restarts=10)
    for c, (share, *values) in enumerate(PUBLISHED_MIXTURES[where]):
        assert float(result.shares[c]) == pytest.approx(share, abs=0.005), (where, c)
        for name, value in zip(NAMES, values, strict=True):
            assert result.types[c][name] == pytest.approx(value, abs=0.005), (where, c, name)


def test_population_profile_draws_types_by_share_and_records_them(tmp_path):
    """``{population: params.json}`` gives each agent a type drawn by the shares (the same on a
    rerun, each agent its own draw), ``type: k`` picks one, and agents.json records it."""
    from cptmarl.training.agent_profiles import describe, parse_agents

    path = tmp_path / "params.json"
    types = [
        {"share": 0.7, "params": INVERSE_S.to_dict()},
        {"share": 0.3, "params": EU_TYPE.to_dict()},
    ]
    record = {"format": "cptmarl-fit-params", "version": 1, "params": INVERSE_S.to_dict()}
    path.write_text(json.dumps({**record, "types": types}))
    names = [f"bidder_{i}" for i in range(400)]
    risks = parse_agents({"population": str(path)}, names)
    drawn = [r.origin["type"] for r in risks]
    assert 0.63 < drawn.count(1) / 400 < 0.77  # binomial(400, 0.7): sd 0.023
    assert [r.origin["type"] for r in parse_agents({"population": str(path)}, names)] == drawn
    assert risks[drawn.index(2)].params == EU_TYPE
    picked = parse_agents({"population": str(path), "type": 2}, names[:3])
    assert all(r.params == EU_TYPE and r.origin["how"] == "chosen" for r in picked)
    row = describe(risks[:1], names[:1], [1], [1])[0]
    assert row["population"]["type"] == drawn[0] and row["params"]["weighting"] == "llo"
    with pytest.raises(UserError, match=r"type must be a whole number in 1..2, got 3"):
        parse_agents({"population": str(path), "type": 3}, names[:1])
    path.write_text(json.dumps(record))
    with pytest.raises(UserError, match="has no 'types'"):
        parse_agents({"population": str(path)}, names[:1])


def test_population_casino_config_trains_and_the_example_reads_each_type(tmp_path, monkeypatch):
    """docs/fit/population-casino.yaml (six players drawn from the fitted types, T6's rules),
    shortened: trains, evaluates, and examples/population_casino.py sets each drawn type's
    exposure against the sophisticated policy of its own parameters."""
    import subprocess
    import sys

    from cptmarl.reproduction.stats import load_run
    from cptmarl.reproduction.theory_checks import casino_policy_curve

    root = Path(__file__).resolve().parents[1]
    fit = tmp_path / "runs" / "fit-mix-all"
    fit.mkdir(parents=True)
    types = [
        {"share": 0.5, "params": INVERSE_S.to_dict()},
        {"share": 0.3, "params": EU_TYPE.to_dict()},
        {"share": 0.2, "params": INVERSE_S.replace(elevation_gain=0.5).to_dict()},
    ]
    record = {"format": "cptmarl-fit-params", "version": 1, "params": INVERSE_S.to_dict()}
    (fit / "params.json").write_text(json.dumps({**record, "types": types}))
    monkeypatch.chdir(tmp_path)
    config = str(root / "docs" / "fit" / "population-casino.yaml")
    short = ["--iterations", "2", "--seeds", "0", "--set", "compile=false", "--quiet"]
    assert main(["train", "--config", config, "--out", "run", *short]) == 0
    monkeypatch.chdir(fit)  # the run still finds its population from elsewhere
    assert main(["evaluate", str(tmp_path / "run")]) == 0
    run = load_run(tmp_path / "run")
    drawn = [a["population"]["type"] for a in run.agents]
    assert len(drawn) == 6 and set(drawn) == {1, 2, 3}  # this draw holds every type
    gains = run.policy["gain"]
    # each player is judged by its own type: type 3's policy is not type 1's
    first, third = (f"player_{drawn.index(k)}" for k in (1, 3))
    assert (casino_policy_curve(run, first, gains) != casino_policy_curve(run, third, gains)).any()
    done = subprocess.run(
        [sys.executable, str(root / "examples" / "population_casino.py"), str(tmp_path / "run")],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.count("after losses: learned") == 3 and "type 3 (share 0.20)" in done.stdout
    assert (tmp_path / "run" / "population_casino.png").is_file()
