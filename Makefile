# Two commands for a fresh machine: `make demo` (the main job) and `make test` (the test suite).
# Both create .venv, install torch 2.13.0 (CPU) first, then this package with its dev extras.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test lint format bench bench-peers clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	OMP_NUM_THREADS=1 $(BIN)/cptmarl reproduce --profile quick --jobs 2 --out runs/quick

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	OMP_NUM_THREADS=1 $(BIN)/pytest

lint: $(STAMP)
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

bench: $(STAMP)
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/cpt_estimate.py
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/envs.py
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/rollout.py
	$(BIN)/python benchmarks/learner.py
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/checkpoints.py
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/pettingzoo_vector.py

# cptmarl against the TorchRL MADDPG tutorial and BenchMARL on the same work (the team's timing
# script in ../shared/peers, which installs the peers into a temporary folder on first use).
PEERS ?= ../shared/peers/run.sh
bench-peers: $(STAMP)
	@test -f $(PEERS) || { echo "bench-peers needs the peers script at $(PEERS) (set PEERS=...)"; exit 2; }
	{ echo '# cptmarl vs peers'; echo; echo 'Command: `make bench-peers` (THREADS="1 2" $(PEERS))'; \
	  echo "Machine: $$(nproc) cores, $$(date -u +%Y-%m-%d)"; echo; \
	  THREADS="1 2" CPT_PY=$(CURDIR)/$(BIN)/python bash $(PEERS) 2>/dev/null | grep -v '^round'; } \
	  > benchmarks/results/peers.md.tmp
	$(BIN)/python benchmarks/peers_one_thread.py < benchmarks/results/peers.md.tmp \
	  > benchmarks/results/peers.one-thread.tmp
	cat benchmarks/results/peers.one-thread.tmp >> benchmarks/results/peers.md.tmp
	rm benchmarks/results/peers.one-thread.tmp
	mv benchmarks/results/peers.md.tmp benchmarks/results/peers.md
	cat benchmarks/results/peers.md

clean:
	rm -rf $(VENV) build src/*.egg-info .pytest_cache .ruff_cache
