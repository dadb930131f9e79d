#!/usr/bin/env bash
# For ../shared/peers/run.sh as CPT_PY: run.sh calls "$CPT_PY" -m cptmarl.cli train ARGS, and this
# runs the same command with --compile (make bench-peers; COMPILE=0 times the eager updates).
exec "${CPT_REAL_PY:-$(cd "$(dirname "$0")/.." && pwd)/.venv/bin/python}" "$@" --compile
