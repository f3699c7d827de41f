#!/usr/bin/env bash
# The main job on a built-in example: simulate a drone flight (the target leaves and re-enters the
# view), track it with the back-end, and evaluate against the ground truth.
# Outputs go to runs/demo/ (poses.csv, TUM trajectories, metrics.json, error plots).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
export PYOPENGL_PLATFORM="${PYOPENGL_PLATFORM:-egl}"
export MPLBACKEND=Agg
out=runs/demo
rm -rf "$out"
.venv/bin/raptor simulate --scenario drone --seed 7 --out "$out/seq"
.venv/bin/raptor track "$out/seq" --out "$out/track"
.venv/bin/raptor evaluate "$out/seq" "$out/track/poses.csv" --out "$out/eval"
echo "demo outputs: $out/track (poses.csv, tum/), $out/eval (metrics.json, plots)"
