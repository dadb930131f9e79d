"""Figures draw from whatever runs are there and say what is missing."""

import numpy as np

from cptmarl.reproduction import figures
from cptmarl.reproduction.stats import RunData


def _run(name, cols, agents, bids=None):
    cols = {k: np.asarray(v, dtype=float) for k, v in cols.items()}
    return RunData(name, [0, 1], np.arange(5), cols, agents, bids=bids)


def test_every_figure_writes_png_and_pdf_even_with_missing_runs(tmp_path):
    for fig_id, stem in figures.FIGURE_FILES.items():
        paths, _ = figures.make_figure(fig_id, {}, tmp_path)
        assert sorted(p.name for p in paths) == [f"{stem}.pdf", f"{stem}.png"]
        assert all(p.stat().st_size > 0 for p in paths)


def test_fig4_and_fig5_notes(tmp_path):
    agents = [{"name": "agent_0", "risk": "cpt"}]
    dyn = _run("spread-dynamic", {"reward/mean": np.ones((2, 5))}, agents)
    _, note = figures.make_figure("fig4", {"spread-dynamic": dyn}, tmp_path)
    assert "no cpt/" in note
    dyn.columns["cpt/agent_0/alpha"] = np.ones((2, 5))
    _, note = figures.make_figure("fig4", {"spread-dynamic": dyn}, tmp_path)
    assert note == ""
    bidders = [{"name": f"bidder_{i}", "risk": "neutral"} for i in range(2)]
    auc = _run("auction-cpt", {"reward/bidder_0": np.zeros((2, 5))}, bidders)
    _, note = figures.make_figure("fig5", {"auction-cpt": auc}, tmp_path)
    assert "auction-cpt has no bids.csv" in note and "auction-neutral" in note
    _, note = figures.make_figure("fig7", {}, tmp_path)
    assert note.startswith("missing frames")
