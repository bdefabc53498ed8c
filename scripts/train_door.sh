#!/usr/bin/env bash
# Renders the door category's training data, fits its mean-pose statistics and trains DICArt
# on it, and with ANCSH=1 trains A-NCSH beside it on the other core (as it was first run); every step
# resumes where it stopped (gen-data by shard, training from OUT/last.pt). Progress goes to
# runs/train-door.log and runs/ancsh-door.log. Run: nohup bash scripts/train_door.sh &
set -euo pipefail
cd "$(dirname "$0")/.."
A=.venv/bin/apeloop
WORKERS=${WORKERS:-1}
THREADS=${THREADS:-1}
{
  $A gen-data --category door --split train --samples 3000 --workers "$WORKERS" --out data/door-train
  $A gen-data --category door --split val --samples 500 --workers "$WORKERS" --out data/door-val
  $A fit-mean-pose --category door --data data/door-train --out tasks/kits/mean_pose_stats/door.json
  if [ "${ANCSH:-0}" = 1 ]; then
    $A train-ancsh --category door --data data/door-train --val data/door-val --out runs/ancsh-door --epochs 30 \
      >> runs/ancsh-door.log 2>&1 &
  fi
  $A train --category door --data data/door-train --val data/door-val --epochs 60 --threads "$THREADS" --out runs/train-door
  wait
} >> runs/train-door.log 2>&1
