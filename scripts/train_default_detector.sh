#!/usr/bin/env bash
# Train raptor's default detector (src/raptor/data/detector.onnx) from scratch on rendered data.
#
# 1. renders a YOLO dataset of random drone / tabletop scenes with the built-in classes
#    (quadrotor, bottle, bowl, camera, can, laptop, mug): raptor simulate --render --dataset yolo
# 2. trains the compact anchor-free detector on it with torch on the CPU: raptor train-detector
#
# Needs the render and train extras (pyrender, trimesh; torch==2.13.0).
# The defaults reproduce the shipped model (~16 min on a 2-core machine; 3 output levels,
# uniform sampling). Override with the variables below, e.g. the stride-4 level and
# small-object oversampling that the code offers for distant drones (untrained so far):
#   FINE_LEVEL=1 SMALL_WEIGHT=3 COUNT=3000 EPOCHS=30 scripts/train_default_detector.sh
set -euo pipefail
cd "$(dirname "$0")/.."

COUNT=${COUNT:-600}           # rendered images (train + val, 20 % of scenes go to val)
SEED=${SEED:-0}               # dataset seed (the benchmark renders its own scenes with seed 1000+)
EPOCHS=${EPOCHS:-10}
IMGSZ=${IMGSZ:-320}
WIDTH=${WIDTH:-12}
BATCH=${BATCH:-16}
THREADS=${THREADS:-2}
FINE_LEVEL=${FINE_LEVEL:-0}   # 1: add the stride-4 output level (objects < ~16 px at the input)
SMALL_WEIGHT=${SMALL_WEIGHT:-1}  # draw images with a box < 24 px (input) this many times as often
DATA=${DATA:-build/detector_dataset}
OUT=${OUT:-src/raptor/data/detector.onnx}

if [ ! -f "$DATA/data.yaml" ] || [ "${RERENDER:-0}" = 1 ]; then
  .venv/bin/raptor simulate --render --dataset yolo --count "$COUNT" --seed "$SEED" --out "$DATA"
fi
.venv/bin/raptor train-detector "$DATA" --out "$OUT" --epochs "$EPOCHS" --imgsz "$IMGSZ" \
  --batch "$BATCH" --width "$WIDTH" --threads "$THREADS" --seed "$SEED" \
  --small-weight "$SMALL_WEIGHT" $([ "$FINE_LEVEL" = 1 ] || echo --no-fine-level)
ls -l "$OUT"
