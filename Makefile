# Two commands for a fresh machine: `make demo` (the main job) and `make test` (the test suite).
# Both create .venv, install torch 2.13.0 (CPU) first, then this package with its dev extras, all
# through constraints.txt: the exact versions the suite last passed with (`make lock` renews it).
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
LOCK   := constraints.txt
# The drift check's venv: the newest versions pyproject.toml's ranges allow, no lock.
LATEST     ?= .venv-latest
LATEST_BIN := $(LATEST)/bin
TORCH      := torch==2.13.0

.PHONY: demo test test-slow docs test-latest lock lint format bench bench-peers bench-gpu clean

$(STAMP): pyproject.toml $(LOCK)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -c $(LOCK) $(TORCH)
	$(BIN)/pip install --quiet -c $(LOCK) -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	OMP_NUM_THREADS=1 $(BIN)/cptmarl reproduce --profile quick --jobs 2 --out runs/quick

# The suite on TEST_WORKERS processes (pytest-xdist), one torch thread each; --dist loadscope
# keeps each test file on one worker, so a file's module fixtures (a trained run, the built docs
# site, the wheel, the Ray cluster) are made once. TEST_WORKERS=0: one process, as before.
TEST_WORKERS ?= 2
test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	OMP_NUM_THREADS=1 $(BIN)/pytest -n $(TEST_WORKERS) --dist loadscope

# The slow tests (@pytest.mark.slow: learning at the presets' budgets, minutes each; Ray on a
# simulated cluster and killed drivers, docs/sweeps.md), which `make test` and CI leave out.
test-slow: $(STAMP)
	OMP_NUM_THREADS=1 $(BIN)/pytest -m slow -n $(TEST_WORKERS) --dist loadscope

# The docs site (mkdocs.yml: docs/*.md and the API reference from the docstrings) into site/;
# --strict: any warning (a broken link, a docstring mkdocstrings cannot read) fails the build.
docs: $(STAMP)
	$(BIN)/mkdocs build --strict --site-dir site

# Drift check (not part of CI): a fresh venv with the newest releases the ranges allow, then the
# suite. Run it before `make lock`, and whenever a fresh machine might see new releases.
test-latest:
	rm -rf $(LATEST)
	$(PYTHON) -m venv $(LATEST)
	$(LATEST_BIN)/pip install --quiet --upgrade pip
	echo '$(TORCH)' > $(LATEST)/torch.txt
	$(LATEST_BIN)/pip install --quiet $(TORCH)
	# torch held at 2.13.0 (-c): an eager upgrade would fetch a multi-GB CUDA build of a newer one
	$(LATEST_BIN)/pip install --quiet -c $(LATEST)/torch.txt --upgrade --upgrade-strategy eager \
	  -e '.[dev]'
	$(LATEST_BIN)/pip freeze --exclude-editable > $(LATEST)/tested.txt
	OMP_NUM_THREADS=1 $(LATEST_BIN)/pytest

# Renew the lock from what `make test-latest` just tested: its venv's exact versions (torch
# 2.13.0+cpu written as the plain 2.13.0 that `pip install torch==2.13.0` takes from disk).
lock: test-latest
	{ echo '# The versions `make test` passed with; written by `make lock` (do not edit by hand).'; \
	  echo '# Used by the Makefile as pip constraints: pip install -c constraints.txt ...'; \
	  sed 's/^torch==.*/$(TORCH)/' $(LATEST)/tested.txt; } > $(LOCK).tmp
	mv $(LOCK).tmp $(LOCK)

lint: $(STAMP)
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

# Every results file in benchmarks/results/ but the one-off records (paper_profile_repeat.*,
# paper_profile_slices.md, paper-profile-run/: a given reproduction's), gpu.md (make bench-gpu)
# and peers*.md (make bench-peers). benchmarks/README.md lists them.
bench: $(STAMP)
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/cpt_estimate.py
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/envs.py
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/rollout.py
	$(BIN)/python benchmarks/learner.py
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/compile.py
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/checkpoints.py
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/quantile_loss.py
	$(BIN)/python benchmarks/allocator.py
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/paper_profile.py --floors benchmarks/results/paper_profile.json --measured benchmarks/results/paper-profile-run
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/pettingzoo_vector.py
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/fit.py
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/verify.py
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/verify_learned.py
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/verify_casino.py
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/scaling.py

# The CUDA tests and GPU timings into benchmarks/results/gpu.md ("not measured" without a GPU).
bench-gpu: $(STAMP)
	bash benchmarks/gpu.sh

# cptmarl against the TorchRL MADDPG tutorial and BenchMARL on the same work (the team's timing
# script in ../shared/peers, which installs the peers into a temporary folder on first use).
PEERS ?= ../shared/peers/run.sh
# COMPILE=1 (default): cptmarl with --compile, its fastest setting; COMPILE=0: eager updates
COMPILE ?= 1
# interleaved rounds of every system; each system's best round counts. 4, not the script's 2:
# one system's time moves by up to 1.6x from round to round with the host, and 2-round calls
# gave 4.1-5.5x the tutorial where the 4-round one gave 6.07x (benchmarks/results/peers.md)
PEERS_ROUNDS ?= 4
# Spread's agents (and landmarks) for every system; several (PEERS_AGENTS="3 6 12 24") write
# benchmarks/results/peers-scaling.md with one row of ratios per N
PEERS_AGENTS ?= 3
# cptmarl's critic_layout, one for every N or one per N (PEERS_LAYOUT="default shared_pooled")
PEERS_LAYOUT ?= default
bench-peers: $(STAMP)
	$(BIN)/python benchmarks/peers.py --script $(PEERS) --rounds $(PEERS_ROUNDS) \
	  --agents $(PEERS_AGENTS) --layout $(PEERS_LAYOUT) $(if $(filter 0,$(COMPILE)),--no-compile)

clean:
	rm -rf $(VENV) $(LATEST) build dist site src/*.egg-info .pytest_cache .ruff_cache
