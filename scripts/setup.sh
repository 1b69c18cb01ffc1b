#!/usr/bin/env bash
# Sets up the project in ./.venv: torch (2.13.0 CPU build unless a torch is already
# installed, e.g. a CUDA build on a GPU machine), the package and its test tools.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [[ ! -x .venv/bin/python ]]; then
  # --system-site-packages keeps a torch that the machine already has.
  if "$PY" -c "import torch" 2>/dev/null; then
    "$PY" -m venv --system-site-packages .venv
  else
    "$PY" -m venv .venv
  fi
fi
.venv/bin/python -m pip install -q --upgrade pip
if ! .venv/bin/python -c "import torch" 2>/dev/null; then
  .venv/bin/python -m pip install -q "torch==2.13.0"
fi
.venv/bin/python -m pip install -q -e ".[dev]"
# The package's bytecode, once: where PYTHONDONTWRITEBYTECODE is set (CI machines do), every stage and
# worker process would otherwise compile the package again (about 0.25 s each, 100-odd per dvc repro).
.venv/bin/python -m compileall -q src/lvdiffusor >/dev/null
# Experiments need a git identity; set a local one only where none exists.
if git rev-parse --git-dir >/dev/null 2>&1; then
  git config user.name >/dev/null || git config user.name "lvdiffusor"
  git config user.email >/dev/null || git config user.email "lvdiffusor@localhost"
fi
echo "setup done: $(.venv/bin/python -c 'import torch, lvdiffusor; print("torch", torch.__version__, "lvdiffusor", lvdiffusor.__version__)')"
