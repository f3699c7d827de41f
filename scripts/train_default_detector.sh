#!/usr/bin/env bash
# Train raptor's default detector (src/raptor/data/detector.onnx) from scratch on rendered data.
#
# 1. renders a YOLO dataset of random drone / tabletop scenes with the built-in classes
#    (quadrotor, bottle, bowl, camera, can, laptop, mug): raptor simulate --render --dataset yolo
# 2. trains the compact anchor-free detector on it with torch on the CPU: raptor train-detector
#
# Needs the render and train extras (pyrender, trimesh; torch==2.13.0).
# Sized for ~30-40 min on a 2-core machine; override with the variables below, e.g.
#   COUNT=3000 EPOCHS=20 scripts/train_default_detector.sh
set -euo pipefail
cd "$(dirname "$0")/.."

COUNT=${COUNT:-1000}          # rendered images (train + val, 20 % of scenes go to val)
SEED=${SEED:-0}               # dataset seed (the benchmark renders its own scenes with seed 1000+)
EPOCHS=${EPOCHS:-8}
IMGSZ=${IMGSZ:-320}
WIDTH=${WIDTH:-12}
BATCH=${BATCH:-16}
THREADS=${THREADS:-2}
DATA=${DATA:-build/detector_dataset}
OUT=${OUT:-src/raptor/data/detector.onnx}

if [ ! -f "$DATA/data.yaml" ] || [ "${RERENDER:-0}" = 1 ]; then
  .venv/bin/raptor simulate --render --dataset yolo --count "$COUNT" --seed "$SEED" --out "$DATA"
fi
.venv/bin/raptor train-detector "$DATA" --out "$OUT" --epochs "$EPOCHS" --imgsz "$IMGSZ" \
  --batch "$BATCH" --width "$WIDTH" --threads "$THREADS" --seed "$SEED"
ls -l "$OUT"
