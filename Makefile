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

# The slow tests (@pytest.mark.slow: learning at the presets' budgets, minutes each), which
# `make test` and CI leave out.
test-slow: $(STAMP)
	OMP_NUM_THREADS=1 $(BIN)/pytest -m slow -n $(TEST_WORKERS) --dist loadscope

# The slow tests (long learning checks; Ray on a simulated cluster, killed drivers: see
# docs/sweeps.md). Not part of `make test`; CI may skip them.
test-slow: $(STAMP)
	OMP_NUM_THREADS=1 $(BIN)/pytest -m slow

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
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/compiled_adam.py
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/checkpoints.py
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/quantile_loss.py
	$(BIN)/python benchmarks/allocator.py
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/paper_profile.py --floors benchmarks/results/paper_profile.json --measured benchmarks/results/paper-profile-run
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/pettingzoo_vector.py
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/fit.py
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/verify.py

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
PEERS_OUT = benchmarks/results/$(if $(filter 0,$(COMPILE)),peers-eager,peers).md
PEERS_PY = $(if $(filter 0,$(COMPILE)),$(CURDIR)/$(BIN)/python,$(CURDIR)/benchmarks/cptmarl_compiled.sh)
bench-peers: $(STAMP)
	@test -f $(PEERS) || { echo "bench-peers needs the peers script at $(PEERS) (set PEERS=...)"; exit 2; }
	@# the script summarises every run folder it finds: an earlier call's with more rounds too
	rm -rf "$${PEERS_DIR:-$${TMPDIR:-/tmp}/cptmarl-peers}/runs"
	{ echo '# cptmarl vs peers'; echo; \
	  echo 'Command: `make bench-peers COMPILE=$(COMPILE) PEERS_ROUNDS=$(PEERS_ROUNDS)` (THREADS="1 2" $(PEERS) 15 $(PEERS_ROUNDS); cptmarl $(if $(filter 0,$(COMPILE)),with eager updates,with --compile))'; \
	  echo "Machine: $$(nproc) cores, $$(date -u +%Y-%m-%d)"; echo; \
	  THREADS="1 2" CPT_PY=$(PEERS_PY) bash $(PEERS) 15 $(PEERS_ROUNDS) 2>/dev/null | grep -v '^round'; } \
	  > $(PEERS_OUT).tmp
	$(BIN)/python benchmarks/peers_one_thread.py < $(PEERS_OUT).tmp > $(PEERS_OUT).one-thread
	cat $(PEERS_OUT).one-thread >> $(PEERS_OUT).tmp
	rm $(PEERS_OUT).one-thread
	mv $(PEERS_OUT).tmp $(PEERS_OUT)
	cat $(PEERS_OUT)

clean:
	rm -rf $(VENV) $(LATEST) build dist site src/*.egg-info .pytest_cache .ruff_cache
