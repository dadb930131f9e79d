#!/usr/bin/env bash
# For ../shared/peers/run.sh as CPT_PY: run.sh calls "$CPT_PY" -m cptmarl.cli train ARGS, and this
# runs the same command with the options in CPTMARL_PEERS_ARGS appended (benchmarks/peers.py sets
# them: --compile unless --no-compile, and --set critic_layout=NAME).
# shellcheck disable=SC2086  # the options are meant to be split into words
exec "${CPT_REAL_PY:-$(cd "$(dirname "$0")/.." && pwd)/.venv/bin/python}" "$@" ${CPTMARL_PEERS_ARGS:-}
