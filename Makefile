# Two commands on a fresh machine:  `make train`  and  `make test`.
# Both create the virtual environment in .venv when it is missing or older than
# pyproject.toml. torch is installed first and pinned to 2.14.1, the build
# torchrl 0.15's compiled extension is made for.

PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
TORCH_SPEC := torch==2.14.1
ARGS ?=

.PHONY: venv train train-mimo report report-mimo test test-fast bench catalogue soak lint clean ablations mutation model-error results results-quick wheel-check docs

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --no-cache-dir --upgrade pip
	$(PY) -m pip install --quiet --no-cache-dir "$(TORCH_SPEC)"
	$(PY) -m pip install --quiet --no-cache-dir -e ".[dev,docs,ray,sb3,pcgym]"
	touch $(STAMP)

train: $(STAMP)
	$(PY) recipes/ddpg_siso.py $(ARGS)

train-mimo: $(STAMP)
	$(PY) recipes/ddpg_mimo.py $(ARGS)

# The evaluation of docs/benchmarks/baselines.md: train the reported controller, then its report/ vs PI, MPC.
report: $(STAMP)
	$(PY) recipes/ddpg_siso.py preset=noise_robust run_dir=runs/siso_robust $(ARGS)
	$(PY) recipes/evaluate.py run=runs/siso_robust

report-mimo: $(STAMP)
	$(PY) recipes/ddpg_mimo.py run_dir=runs/mimo $(ARGS)
	$(PY) recipes/evaluate.py run=runs/mimo

# On every core (pytest-xdist): tests that share a Ray instance or a trained fixture run
# in one worker (`xdist_group`), the slow ones start first (tests/conftest.py); every
# phase of 0.5 s or more is printed at the end, so a CI log says where the time goes
# (benchmarks/ci_time.py tables it). Bytecode is written even where the environment says not
# to (PYTHONDONTWRITEBYTECODE): the suite's forty-odd Python processes (recipes, a notebook
# kernel, Ray workers) then read the package's compiled modules instead of compiling them
# each (0.15 s a process), and a second run reads pytest's rewritten test modules (about
# 5 s of CPU a worker in a run that writes them).
WRITE_BYTECODE := env -u PYTHONDONTWRITEBYTECODE

test: $(STAMP)
	$(WRITE_BYTECODE) $(PY) -m pytest -q -n auto --dist loadgroup --durations=0 --durations-min=0.5 $(ARGS)

test-fast: $(STAMP)
	$(WRITE_BYTECODE) $(PY) -m pytest -q -n auto --dist loadgroup -m "not slow" $(ARGS)

bench: $(STAMP)
	$(PY) benchmarks/env_throughput.py
	$(PY) benchmarks/time_to_solve.py
	$(PY) benchmarks/tracking_quality.py

# Every catalogue plant with the recipe defaults beside SIMC PI and MPC (3 seeds, 10 min each).
catalogue: $(STAMP)
	$(PY) benchmarks/catalogue.py $(ARGS)

# Nominal-trained, family-trained and family-trained GRU controllers on the model-error
# grid, 3 seeds per plant (docs/model_error.md; about 10-25 min a plant, reusing the runs of
# runs/model_error that this commit finished), each written to its results file, then the
# pages.
model-error: $(STAMP)
	for p in fopdt sopdt paper_machine; do $(PY) benchmarks/model_error.py --plant $$p \
		--kinds nominal robust memory --results docs/results/model_error_$$p.json $(ARGS) || exit 1; done
	$(PY) tools/results_pages.py

# Every study with a results file (docs/results/), re-run on this machine, then the pages
# regenerated from the files (tools/results_pages.py): about 6 hours on a 2-core machine,
# most of it the model-error grids, the ablations, the mutation run and the NMPC oracle;
# `results-quick` the cheap ones (a few minutes).
results: model-error ablations mutation
	$(PY) benchmarks/model_error.py --plant delay_dominant --seeds 0 \
		--results docs/results/model_error_delay_dominant.json
	$(PY) benchmarks/model_error.py --plant integrating --results docs/results/model_error_integrating.json
	$(PY) benchmarks/model_error.py --plant unstable --kinds nominal \
		--results docs/results/model_error_unstable.json
	$(PY) benchmarks/model_error.py --plant quadruple_tank_nmp --seeds 0 --kinds nominal \
		--results docs/results/model_error_quadruple_tank_nmp.json
	$(PY) benchmarks/tracking_quality.py --results docs/results/tracking_quality_siso.json
	$(PY) benchmarks/tracking_quality.py --recipe ddpg_mimo --preset fast --seeds 0 1 2 \
		--scenarios nominal mimo_output_noise --results docs/results/tracking_quality_mimo.json
	$(PY) benchmarks/time_to_solve.py --results docs/results/time_to_solve.json
	$(PY) benchmarks/env_throughput.py --results docs/results/env_throughput.json
	$(PY) benchmarks/update_cost.py --results docs/results/update_cost.json
	$(PY) benchmarks/compare_sb3.py --seeds 0 1 2 --budget 300 --jobs 2 \
		--results docs/results/compare_sb3.json
	$(PY) benchmarks/relearn.py --seeds 0 1 2 --noise 0.01 --model-free \
		--figure docs/figures/relearn.png --results docs/results/relearn.json
	$(PY) benchmarks/scaling.py --figure docs/figures/scaling.png --results docs/results/scaling.json
	$(PY) benchmarks/profile_training.py --frames 16384 --results docs/results/profile_training.json
	$(PY) benchmarks/profile_training.py --frames 16384 --set loss.implementation=torchrl \
		--results docs/results/profile_training_torchrl.json
	rm -rf runs/results/baselines_siso runs/results/baselines_siso_fast runs/results/baselines_mimo
	$(PY) benchmarks/baselines.py --recipe ddpg_siso --set preset=noise_robust \
		--run-dir runs/results/baselines_siso --results docs/results/baselines_siso.json
	$(PY) benchmarks/baselines.py --recipe ddpg_siso --run-dir runs/results/baselines_siso_fast \
		--results docs/results/baselines_siso_fast.json
	$(PY) benchmarks/baselines.py --recipe ddpg_mimo --run-dir runs/results/baselines_mimo \
		--results docs/results/baselines_mimo.json
	rm -rf runs/results/catalogue_iu
	$(PY) benchmarks/catalogue.py --plants integrating unstable --seeds 0 1 2 --max-wall 600 \
		--out runs/results/catalogue_iu --results docs/results/catalogue_integrating_unstable.json
	rm -rf runs/results/catalogue_qt
	$(PY) benchmarks/catalogue.py --plants quadruple_tank quadruple_tank_nmp --seeds 0 1 2 \
		--max-wall 600 --out runs/results/catalogue_qt --results docs/results/catalogue_quadruple_tank.json
	for p in cstr van_de_vusse four_tank; do $(PY) benchmarks/nonlinear.py --plant $$p \
		--results docs/results/nonlinear_$$p.json || exit 1; done
	$(PY) benchmarks/model_error.py --plant cstr --family-gain 0.8 1.2 \
		--results docs/results/model_error_cstr.json
	$(PY) benchmarks/compare_pcgym_task.py --seeds 0 1 2 --sb3-seeds 1 --budget 1200 \
		--sb3-steps 50000 --eval-every 2000 --jobs 2 --results docs/results/pcgym_cstr_task.json
	$(PY) benchmarks/compare_pcgym.py --results docs/results/compare_pcgym.json
	rm -rf runs/results/soak
	$(PY) benchmarks/soak.py --out runs/results/soak --results docs/results/soak.json
	$(PY) benchmarks/time_to_solve.py --presets fast --seeds 0 1 2 3 4 --stability 0 \
		--implementations direct torchrl --results docs/results/time_to_solve_implementations.json
	rm -rf runs/results/catalogue_linear runs/results/catalogue_dd runs/results/catalogue_inv
	$(PY) benchmarks/catalogue.py --plants fopdt sopdt lag_dominant wood_berry --seeds 0 1 2 \
		--out runs/results/catalogue_linear --results docs/results/catalogue_linear.json
	# the two slow loops (about 35 min), one one-thread process each, side by side
	OMP_NUM_THREADS=1 $(PY) benchmarks/catalogue.py --plants delay_dominant --seeds 0 1 2 \
		--out runs/results/catalogue_dd --results docs/results/catalogue_delay_dominant.json & \
	dd=$$!; OMP_NUM_THREADS=1 $(PY) benchmarks/catalogue.py --plants inverse_response \
		--seeds 0 1 2 --out runs/results/catalogue_inv \
		--results docs/results/catalogue_inverse_response.json; inv=$$?; \
	wait $$dd && test $$inv -eq 0
	$(PY) benchmarks/ci_time.py --results docs/results/ci_time.json
	$(PY) tools/results_pages.py

results-quick: $(STAMP)
	$(PY) benchmarks/env_throughput.py --results docs/results/env_throughput.json
	$(PY) benchmarks/update_cost.py --results docs/results/update_cost.json
	$(PY) benchmarks/time_to_solve.py --presets fast --seeds 0 1 2 --stability 0 \
		--results docs/results/time_to_solve_quick.json
	$(PY) benchmarks/model_error.py --plant paper_machine --kinds nominal robust memory \
		--results docs/results/model_error_paper_machine.json
	rm -rf runs/results_quick/catalogue
	$(PY) benchmarks/catalogue.py --plants fopdt --seeds 0 --out runs/results_quick/catalogue \
		--results docs/results/catalogue_quick.json
	$(PY) tools/results_pages.py

# 30 minutes of MIMO training with periodic checkpoints; memory and checkpoints watched.
soak: $(STAMP)
	$(PY) benchmarks/soak.py $(ARGS)

# Mutation testing (mutmut, configured in pyproject.toml) of the metrics, rewards, criterion,
# agents and baselines against the fast tests; prints the kill rate per module (target 90 %)
# and writes it, with every mutant not killed, to its results file, then the pages
# (docs/testing.md, docs/mutation_survivors.md): about 1 h 15 min on a 2-core machine. A
# module under the target is a measured result the page states: it does not stop `make results`.
mutation: $(STAMP)
	rm -rf mutants
	OMP_NUM_THREADS=1 $(PY) -m mutmut run --max-children 2 > /dev/null || true
	OMP_NUM_THREADS=1 $(PY) tools/mutation.py --recheck --results docs/results/mutation.json $(ARGS) \
		|| echo "mutation.py exited non-zero: a module under the target (its table above), or an error"
	$(PY) tools/results_pages.py

# The wheel a user installs: built, twine-checked, installed (not editable) into a fresh
# environment, then `torchrl-pc train` and `torchrl-pc evaluate` from outside the checkout.
wheel-check: $(STAMP)
	TORCH_SPEC="$(TORCH_SPEC)" PY=$(PY) PYTHON=$(PYTHON) tools/wheel_check.sh

# The docs site into site/ (mkdocs-material, API reference from the docstrings), warnings as
# errors.
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict --quiet

lint: $(STAMP)
	$(PY) -m ruff check torchrl_pc recipes tests benchmarks notebooks/execute.py tools
	$(PY) -m ruff format --check torchrl_pc recipes tests benchmarks notebooks/execute.py tools

clean:
	rm -rf $(VENV) outputs runs wandb .pytest_cache mutants build dist site

# The ablation notebook executed in place (about 30 min: 100 trials on Ray Tune), its table
# written to docs/results/ablations.json and its page regenerated.
ablations: $(STAMP)
	ABLATION_FIGURE=docs/figures/ablation_curves.png ABLATION_RESULTS=docs/results/ablations.json \
		$(PY) notebooks/execute.py notebooks/ablations.ipynb
	$(PY) tools/results_pages.py
