"""Reproduction of the paper: profiles, findings, statistics, figures, report, the pipeline."""
