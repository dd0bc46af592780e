#!/usr/bin/env bash
# Sets everything up (scripts/setup.sh) and runs the main job end to end at smoke size, on one task:
# demos → training → SID-C, DP3 and the expert on open_drawer's `ood` and `dynamic` cells →
# tables → the results page. Smoke budgets and 2 episodes a cell: the numbers show that the
# pipeline works, not how good a method is. Everything goes to outputs/quickstart/ (never to the
# published results/); demos and checkpoints to the cache.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
OUT="${OUT:-outputs/quickstart}"
for setting in ood dynamic; do
  .venv/bin/bench run --task open_drawer --setting "$setting" --method expert --method sid-closed --method dp3 \
    --profile smoke --workers 2 --results "$OUT"
done
.venv/bin/bench tables --results "$OUT" --seed 0
.venv/bin/bench report html --results "$OUT" --seed 0
echo "[quickstart] smoke-size results (not comparable with the paper): $OUT/tables/seed0/, $OUT/report/seed0/index.html"
