"""seed_tails: every seed of a theory check against its per-seed tolerance."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cptmarl.reproduction import theory_checks as tc
from cptmarl.reproduction.seed_tails import main, seed_tails
from cptmarl.reproduction.stats import load_run

COMMITTED = Path(__file__).resolve().parents[1] / "docs" / "reproduction" / "runs"


def test_the_committed_paper_profile_tails_name_the_seeds_outside(tmp_path, capsys):
    runs = [COMMITTED / "theory-br-cpt", COMMITTED / "theory-casino-neutral"]
    assert main([*map(str, runs), "--out", str(tmp_path), "--title", "committed"]) == 0
    assert "| T2 | `theory-br-cpt` |" in capsys.readouterr().out
    rows = {r["preset"]: r for r in seed_tails({p.name: load_run(p, p.name) for p in runs})}
    t2, t6 = rows["theory-br-cpt"], rows["theory-casino-neutral"]
    # the same per-seed statistic as the finding's (theory_checks), in percent of v_max
    to_br, _ = tc.t2_per_seed(load_run(runs[0], "theory-br-cpt"))
    assert list(t2["per_seed"].values()) == pytest.approx(list(np.round(100 * to_br, 4)))
    assert t2["outside"] == [s for s, d in zip(range(10), to_br, strict=True) if d >= 0.015]
    assert t2["max"] == pytest.approx(100 * to_br.max()) and t2["worst_seed"] == int(to_br.argmax())
    assert t6["outside"] == [] and t6["tolerance"] == "< 0.05"
    assert (tmp_path / "seed_tails.md").is_file() and (tmp_path / "seed_tails.json").is_file()
