#!/usr/bin/env bash
# The main job on a built-in example: render a drone flight (the target leaves and re-enters the
# view and passes behind occluders), run the whole loop on its images (built-in detector and
# `flow` tracker), print the accuracy table, the per-stage timing and the frame rate, and write
# the overlay video and the error plots.
# Detector: `--detector auto` probes the shipped default model on 20 frames of the rendered
# flight; it is used when it finds the drone in at least half of them, otherwise the oracle
# detector (ground-truth boxes) stands in and the run says so in a banner.
# Outputs go to runs/demo/: seq/ (the rendered sequence), track/ (poses.csv, boxes.csv, tum/,
# metrics.json, cdf_*.png, overlay.mp4).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
export PYOPENGL_PLATFORM="${PYOPENGL_PLATFORM:-egl}"
export MPLBACKEND=Agg
out=runs/demo
rm -rf "$out"
# seed 8: two re-entries into the view and ~50 partly hidden frames; its error is near the
# median of the held-out benchmark seeds (docs/BENCHMARKS.md, "Whole loop")
.venv/bin/raptor simulate --scenario drone --render --seed 8 --frames 300 --out "$out/seq"
# detection mode (no init.csv); the simulator's camera trajectory is the robot's odometry
# the default setting: no camera poses (the simulator writes camera_poses.txt; `--ego auto` would
# use them)
.venv/bin/raptor track "$out/seq" --out "$out/track" --no-init --detector auto \
  --video "$out/track/overlay.mp4"
echo "demo outputs: $out/track (poses.csv, boxes.csv, tum/, metrics.json, cdf_*.png, overlay video)"
