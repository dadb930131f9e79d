# The docs site: `make docs` (mkdocs build --strict into site/). Pages are docs/*.md; the API
# reference (docs/api/) is rendered from the docstrings by mkdocstrings. Offline: no web fonts,
# no CDN assets (Material's bundled fonts and icons only).
site_name: cptmarl
site_description: Multi-agent RL with Cumulative Prospect Theory risk attitudes (CPT-MADDPG)
repo_name: cptmarl
docs_dir: docs
site_dir: site
hooks:
  - mkdocs_hooks.py # links to repository files the site does not carry (see the file)

theme:
  name: material
  font: false # the system's fonts: no request to a font CDN when the site is read offline
  features:
    - navigation.sections
    - content.code.copy

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            heading_level: 2
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
            # Args like "locs, probs: [..., K] ..." document two parameters at once; the types
            # are in the signatures
            docstring_options:
              warn_missing_types: false
              warn_unknown_params: false

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight

# The committed reproductions keep their runs' own files (configs, metrics, eval CSVs, requests):
# data for the report, not pages of the site. The reports and figures stay.
exclude_docs: |
  runs/
  requests/
  aggregates/
  *.csv
  *.json
  *.yaml
  *.pdf

validation:
  links:
    not_found: warn
    anchors: warn

nav:
  - Home: index.md
  - Guide:
      - Using it: usage.md
      - Architecture: architecture.md
      - CPT: cpt.md
      - Environments: envs.md
      - Theory: theory.md
      - Verifying agents: verify.md
      - Learner: learner.md
      - Reproduction: reproduction.md
      - Sweeps: sweeps.md
      - Fitting to people: fit.md
      - Development: development.md
  - Results:
      - Summary: results.md
      - Paper profile: reproduction/README.md
      - Paper profile report: reproduction/report.md
      - Theory checks: theory-checks/README.md
      - Theory checks report: theory-checks/report.md
      - Spread settings: spread-settings/README.md
      - Spread settings report: spread-settings/report.md
      - "Sweep: auction lambda x gamma": sweeps/auction-lambda-gamma/README.md
      - "Sweep summary": sweeps/auction-lambda-gamma/summary.md
  - API reference:
      - cptmarl.cpt: api/cpt.md
      - cptmarl.theory: api/theory.md
      - cptmarl.envs: api/envs.md
      - Learner (cptmarl.agents): api/agents.md
      - train, evaluate, config: api/training.md
      - cptmarl.fit: api/fit.md
      - cptmarl.verify: api/verify.md
