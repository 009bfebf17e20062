#!/usr/bin/env bash
# The library as a user installs it: build the wheel, check its metadata, install it (not
# editable) into a fresh environment, and train and evaluate a controller on a catalogue
# plant with the `torchrl-pc` command from a folder outside the checkout.
#
#   TORCH_SPEC=torch==2.14.1 tools/wheel_check.sh     (`make wheel-check` sets both)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}     # the checkout's environment builds the wheel
BASE=${PYTHON:-python3}        # the fresh environment's interpreter
TORCH_SPEC=${TORCH_SPEC:?set TORCH_SPEC, e.g. torch==2.14.1 (the Makefile does)}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

rm -rf dist
"$PY" -m build --wheel --outdir dist .
"$PY" -m twine check --strict dist/*.whl
"$BASE" -m venv "$work/venv"
"$work/venv/bin/pip" install --quiet --upgrade pip
"$work/venv/bin/pip" install --quiet "$TORCH_SPEC"
"$work/venv/bin/pip" install --quiet dist/*.whl

cd "$work"
export WANDB_MODE=offline
venv/bin/torchrl-pc --version
venv/bin/torchrl-pc catalogue
venv/bin/torchrl-pc keys env > keys.txt
grep -q "^env.num_envs = " keys.txt
venv/bin/torchrl-pc train plant=fopdt collector.total_frames=4096 run_dir=run logger.backend=csv
venv/bin/torchrl-pc evaluate run=run scenarios=nominal
test -s run/report/report.md
test -s run/controller.onnx
echo "wheel check: $(ls "$OLDPWD"/dist/*.whl) installs, trains and evaluates outside the checkout"
