#!/usr/bin/env bash
# Train with rl_zoo3 on armbench's shipped hyperparameters, import the run, evaluate it
# (docs/guide/own-controller.md). Needs `pip install "armbench[zoo]"`.
#   STEPS      training steps (default 200000)
#   LOGS       rl_zoo3's log folder (default logs)
#   ZOO_ARGS   extra rl_zoo3 arguments, e.g. "--hyperparams n_envs:8"
set -euo pipefail
STEPS=${STEPS:-200000}
LOGS=${LOGS:-logs}
# shellcheck disable=SC2086
python -m rl_zoo3.train --gym-packages armbench --algo ppo --env armbench/KhanTracking-v0 \
  --conf-file "$(armbench agents hyperparams ppo)" --env-kwargs normalize_actions:True \
  -n "$STEPS" --eval-freq -1 --log-folder "$LOGS" ${ZOO_ARGS:-}
RUN=$(ls -d "$LOGS"/ppo/armbench-KhanTracking-v0_* | sort -V | tail -n 1)
# the run's model.zip and vecnormalize.pkl are pickles we just made: --trust
armbench agents import "$RUN" --out zoo-ppo-khan --trust
armbench evaluate --scenarios khan-quintic --controllers zoo-ppo-khan,lqr --seeds 2 \
  --out zoo-results --no-progress
