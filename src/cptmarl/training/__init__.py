"""Training: config, the runner, evaluation and run-directory io."""
