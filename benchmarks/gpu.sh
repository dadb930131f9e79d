#!/usr/bin/env bash
# The CUDA check and GPU timings, in one script (sized for under 8 minutes on one GPU; not yet run
# on one, so that size is an estimate):
#   1. the CUDA tests (pytest -m cuda: CPU/CUDA agreement of the CPT math, envs, checkpoints,
#      the compiled update);
#   2. one iteration of the peers' work (Simple Spread, 3 agents, 10 envs x 100 steps, 100
#      updates at batch 128, 1 seed), eager and compiled;
#   3. one auction theory preset whole (theory-br-cpt, its own budget and seeds);
#   4. a 10-iteration slice of a Spread preset (spread-moderate, 5 seeds).
# Writes benchmarks/results/gpu.md ($GPU_OUT). Without a CUDA device it writes "not measured" and
# exits 0, so that nothing claims GPU speed that was not measured.
#
#   make bench-gpu                    # or bash benchmarks/gpu.sh, after `make test` built .venv
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
OUT=${GPU_OUT:-benchmarks/results/gpu.md}
RUNS=$(mktemp -d "${TMPDIR:-/tmp}/cptmarl-gpu.XXXXXX")
trap 'rm -rf "$RUNS"' EXIT

if ! "$PY" -c 'import sys, torch; sys.exit(0 if torch.cuda.is_available() else 1)'; then
  { echo "# GPU check"; echo
    echo "not measured: no CUDA device on the machine that ran \`bash benchmarks/gpu.sh\`"
    echo "($(date -u +%Y-%m-%d), torch $("$PY" -c 'import torch; print(torch.__version__)'))."
  } > "$OUT"
  echo "no CUDA device: wrote $OUT (not measured)"
  exit 0
fi

tests_status=passed
"$PY" -m pytest -q -m cuda -p no:cacheprovider > "$RUNS/tests.log" 2>&1 || tests_status=failed

PEERS_ARGS=(--env spread --variant maddpg --seeds 0 --num-envs 10 --batch-size 128
  --updates 100 --set env_kwargs.reward=distance --set steps_per_iteration=100
  --set buffer_size=1000000 --set checkpoint_every=1000 --device cuda --quiet)

"$PY" -m cptmarl.cli train "${PEERS_ARGS[@]}" --iterations 4 --no-compile --out "$RUNS/peers-eager"
"$PY" -m cptmarl.cli train "${PEERS_ARGS[@]}" --iterations 4 --compile --out "$RUNS/peers-compiled"
t1=$(date +%s)
"$PY" -m cptmarl.cli train --config theory-br-cpt --device cuda --quiet --out "$RUNS/theory"
t2=$(date +%s)
"$PY" -m cptmarl.cli train --config spread-moderate --iterations 10 --device cuda --quiet \
  --out "$RUNS/spread"
t3=$(date +%s)

"$PY" - "$RUNS" "$OUT" "$tests_status" "$((t2 - t1))" "$((t3 - t2))" <<'EOF'
import csv, statistics, sys
from pathlib import Path

import torch

runs, out, tests, theory_s, spread_s = Path(sys.argv[1]), Path(sys.argv[2]), *sys.argv[3:]


def per_iteration(run: str, skip: int) -> float:
    """Median wall seconds per iteration after the first ``skip`` (compile, warm-up)."""
    rows = list(csv.DictReader((runs / run / "metrics.csv").open()))
    walls = {int(r["iteration"]): float(r["wall_s"]) for r in rows}
    return statistics.median(w for i, w in walls.items() if i >= skip)


log = (runs / "tests.log").read_text().strip().splitlines()
lines = [
    "# GPU check",
    "",
    "Command: `bash benchmarks/gpu.sh`",
    f"Device: {torch.cuda.get_device_name(0)}, torch {torch.__version__}, "
    f"CUDA {torch.version.cuda}",
    "",
    f"- CUDA tests (`pytest -m cuda`): {tests} ({log[-1] if log else 'no output'})",
    f"- Peers' work (Simple Spread, 1 seed, 10 envs x 100 steps + 100 updates at batch 128), "
    f"median of iterations 2-4: eager {per_iteration('peers-eager', 1):.3f} s per iteration, "
    f"compiled {per_iteration('peers-compiled', 1):.3f} s",
    f"- theory-br-cpt, whole preset (its compile included): {float(theory_s) / 60:.1f} min",
    f"- spread-moderate, 10 iterations x 5 seeds (compile: auto, so compiled; its compile "
    f"included): {spread_s} s, {per_iteration('spread', 1):.2f} s per iteration after the first",
]
out.write_text("\n".join(lines) + "\n")
print("\n".join(lines))
EOF
[ "$tests_status" = passed ] || { echo "CUDA tests failed: see above"; tail -30 "$RUNS/tests.log"; exit 1; }
