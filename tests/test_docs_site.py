"""The docs site builds as `make docs` builds it: mkdocs --strict, so a warning fails the test.

About 5 s on one core. Skipped where the docs extra (mkdocs, mkdocs-material, mkdocstrings) is
not installed.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("mkdocs")
pytest.importorskip("material")
pytest.importorskip("mkdocstrings_handlers.python")

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out


def test_api_reference_is_rendered_from_docstrings(site):
    cpt = (site / "api" / "cpt" / "index.html").read_text(encoding="utf-8")
    for name in ("cpt_value", "cpt_estimate", "CPTParams", "utility.utility"):
        assert f'id="cptmarl.cpt.{name}"' in cpt, name
    theory = (site / "api" / "theory" / "index.html").read_text(encoding="utf-8")
    assert 'id="cptmarl.theory.best_response"' in theory
    training = (site / "api" / "training" / "index.html").read_text(encoding="utf-8")
    assert 'id="cptmarl.training.runner.train"' in training
    fit = (site / "api" / "fit" / "index.html").read_text(encoding="utf-8")
    assert 'id="cptmarl.fit.fit"' in fit


def test_run_files_stay_out_and_repository_links_are_named(site):
    assert not list(site.rglob("*.csv")), "run data (CSV) in the site"
    assert not (site / "reproduction" / "runs").exists()
    assert (site / "reproduction" / "report" / "index.html").exists()
    readme = (site / "reproduction" / "index.html").read_text(encoding="utf-8")
    # a link to a file the site does not carry names its place in the repository instead
    assert "<code>docs/reproduction/findings.json</code> (in the repository)" in readme


def test_no_assets_from_the_network(site):
    """Read offline: no stylesheet, script or font fetched from another host."""
    remote = re.compile(r"<(?:link|script)[^>]*(?:href|src)=\"https?://", re.IGNORECASE)
    for page in site.rglob("*.html"):
        assert not remote.search(page.read_text(encoding="utf-8")), page


#: A reST role as the site shows it: mkdocstrings does not read Sphinx roles, so
#: ":func:`load_data`" in a docstring reaches the page as ":func:<code>load_data</code>".
RAW_ROLE = re.compile(r":(?:func|class|mod|meth|attr|data|exc|obj):(?:`|<code>)")


def test_no_raw_rest_role_in_the_built_pages(site):
    """Cross-references are written as mkdocstrings resolves them ([`name`][path]); a reST role
    left in a docstring would show literally on the page."""
    left = {}
    for page in sorted(site.rglob("*.html")):
        found = RAW_ROLE.findall(page.read_text(encoding="utf-8"))
        if found:
            left[page.relative_to(site).as_posix()] = len(found)
    assert not left, f"raw reST roles on the site (page: count): {left}"
