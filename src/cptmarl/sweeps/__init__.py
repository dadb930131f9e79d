"""cptmarl.sweeps: risk-profile sweeps over config keys, run as Ray Tune trials.

``cptmarl.sweeps.spec.load_sweep`` reads a sweep file, ``cptmarl.sweeps.run.run_sweep``
runs it (Ray is the optional extra ``cptmarl[ray]``; only running needs it) and
``cptmarl.sweeps.report`` writes results.csv, summary.md and heatmaps. See docs/sweeps.md.
"""
