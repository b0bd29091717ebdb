# Two commands do everything on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: venv demo test bench experiment robustness score tune tune_real pareto clean

venv: $(STAMP)

# Re-install only when the requirements or the package metadata change.
$(STAMP): requirements.txt requirements-dev.txt setup.py setup.cfg package.xml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --disable-pip-version-check -r requirements-dev.txt
	$(BIN)/pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation --use-pep517 -e .
	# Compile the numba kernels once: later imports load them from numba's cache.
	$(BIN)/python -m lqrfl_ros.core.compiled
	touch $(STAMP)

demo: venv
	$(BIN)/lqrfl demo --out out/demo

# Three workers on two cores: the ROS tests wait on the wall clock much of the time.
test: venv
	$(BIN)/python -m pytest -q -n 3 --dist loadfile --no-loadscope-reorder test

bench: venv
	$(BIN)/lqrfl bench --json out/bench.json

experiment: venv
	$(BIN)/lqrfl experiment --out out/experiment

robustness: venv
	$(BIN)/lqrfl robustness --out out/robustness

score: venv
	$(BIN)/lqrfl score --out out/score

# The default study, then (tune_real) the real-arm study, by payload and the drawn friction
# and drive.
tune: venv tune_real
	$(BIN)/lqrfl tune --out out/tune

tune_real: venv
	$(BIN)/lqrfl tune --config config/tuning/real_arm.yaml --out out/tune_real \
		--by fc1 torque_lag delay_steps

pareto: venv
	$(BIN)/lqrfl tune --config config/tuning/pareto.yaml --out out/pareto

clean:
	rm -rf $(VENV) build install log out *.egg-info
