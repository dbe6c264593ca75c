# swarmlink developer targets. Every target creates .venv when it is missing.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-slow test-view soak bench lint dialect clean

$(STAMP): pyproject.toml comms/dialect/swarmlink.py
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	$(BIN)/python -m compileall -q comms vehicles estimators controllers ground
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/swarmlink run swarm_small

test: $(STAMP)
	$(BIN)/python -m pytest -q

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow

# swarmlink view's headless screenshots: Rerun renders with Vulkan; Mesa's software driver
# (lavapipe) is enough and is installed here if missing (Debian's package, as root)
test-view: $(STAMP)
	@ls /usr/share/vulkan/icd.d/lvp_icd*.json >/dev/null 2>&1 || \
		DEBIAN_FRONTEND=noninteractive apt-get install -y -q mesa-vulkan-drivers
	$(BIN)/python -m pytest -q -m slow tests/integration/test_view.py

# long runs with recording on: every tick kept, memory flat (about 15 min on 2 cores)
soak: $(STAMP)
	$(BIN)/python -m pytest -q -m slow tests/integration/test_soak.py

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_channel.py
	$(BIN)/python benchmarks/bench_airspace.py
	$(BIN)/python benchmarks/bench_mpcm.py
	$(BIN)/python benchmarks/bench_estimator.py
	$(BIN)/python benchmarks/bench_neighbour_filter.py
	$(BIN)/python benchmarks/bench_nees_band.py
	$(BIN)/python benchmarks/bench_antenna.py
	$(BIN)/python benchmarks/bench_antenna_dt.py
	$(BIN)/python benchmarks/bench_formation.py
	$(BIN)/python benchmarks/bench_lockstep.py
	$(BIN)/python benchmarks/bench_companion.py
	$(BIN)/python benchmarks/bench_fullstack.py
	$(BIN)/python benchmarks/bench_hosts.py
	$(BIN)/python benchmarks/bench_recorder.py
	$(BIN)/python benchmarks/bench_rerun_columns.py

lint: $(STAMP)
	$(BIN)/ruff check .

# Regenerate the project MAVLink dialect module from comms/dialect/swarmlink.xml.
dialect: $(STAMP)
	$(BIN)/python -m comms.dialect.generate

clean:  # also numba's kernel caches, which live in __pycache__
	rm -rf $(VENV) runs .pytest_cache
	find . -name __pycache__ -not -path './.venv/*' -prune -exec rm -rf {} +
