#!/usr/bin/env bash
# One command on a fresh machine: set up ./.venv, then run the whole pipeline on the
# embedded defaults (no network, GPU or model weights).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export PATH="$PWD/.venv/bin:$PATH" MLFLOW_DISABLE_TELEMETRY=true DVC_NO_ANALYTICS=1
dvc repro "$@"
