#!/usr/bin/env bash
# Train raptor's default detector (src/raptor/data/detector.onnx) from scratch on rendered data.
#
# 1. renders a YOLO dataset of random drone / tabletop scenes with the built-in classes
#    (quadrotor, bottle, bowl, camera, can, laptop, mug): raptor simulate --render --dataset yolo
# 2. trains the compact anchor-free detector on it with torch on the CPU: raptor train-detector
#
# Needs the render and train extras (pyrender, trimesh; torch==2.13.0).
# The defaults reproduce the shipped model: 1200 rendered images (seed 0), 416 px input, 16 epochs,
# 3 output levels (strides 8/16/32), images with small boxes drawn 3x as often. Measured on the
# 2-core dev VM: about 2.5 min rendering + 8.6 min training (11.3 min in all) on an otherwise
# quiet machine. Override with the variables below, e.g. the stride-4 level (untrained so far):
#   FINE_LEVEL=1 COUNT=3000 EPOCHS=30 scripts/train_default_detector.sh
set -euo pipefail
cd "$(dirname "$0")/.."

COUNT=${COUNT:-1200}           # rendered images (train + val, 20 % of scenes go to val)
SEED=${SEED:-0}               # dataset seed (the benchmark renders its own scenes with seed 1000+)
EPOCHS=${EPOCHS:-16}
IMGSZ=${IMGSZ:-416}
WIDTH=${WIDTH:-12}
BATCH=${BATCH:-16}
THREADS=${THREADS:-2}
FINE_LEVEL=${FINE_LEVEL:-0}   # 1: add the stride-4 output level (objects < ~16 px at the input)
SMALL_WEIGHT=${SMALL_WEIGHT:-3}  # draw images with a box < 24 px (input) this many times as often
DATA=${DATA:-build/detector_dataset_${COUNT}}
OUT=${OUT:-src/raptor/data/detector.onnx}

if [ ! -f "$DATA/data.yaml" ] || [ "${RERENDER:-0}" = 1 ]; then
  .venv/bin/raptor simulate --render --dataset yolo --count "$COUNT" --seed "$SEED" --out "$DATA"
fi
.venv/bin/raptor train-detector "$DATA" --out "$OUT" --epochs "$EPOCHS" --imgsz "$IMGSZ" \
  --batch "$BATCH" --width "$WIDTH" --threads "$THREADS" --seed "$SEED" \
  --small-weight "$SMALL_WEIGHT" $([ "$FINE_LEVEL" = 1 ] || echo --no-fine-level)
ls -l "$OUT"
