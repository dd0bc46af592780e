#!/usr/bin/env bash
# Sets everything up (scripts/setup.sh) and runs a small default benchmark: the expert on every
# task in the dynamic setting, 3 episodes per stream.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
for task in $(.venv/bin/bench list tasks | awk '{print $1}'); do
  .venv/bin/bench run --task "$task" --setting dynamic --method expert --trials "${TRIALS:-3}"
done
.venv/bin/bench tables --seed 0
