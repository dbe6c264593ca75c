# swarmlink developer targets. Every target creates .venv when it is missing.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# every runtime and test dependency at an exact version with its hashes: the environment the
# stored digests were made with (`make lock` re-resolves it; uv runs in a venv of its own)
LOCK := requirements.lock
UV := $(VENV)/lock-tool/bin/uv
UV_VERSION := 0.13.15

.PHONY: demo test test-slow test-view soak fuzz bench lint dialect lock digests determinism clean

$(STAMP): pyproject.toml $(LOCK) comms/dialect/swarmlink.py
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --require-hashes -r $(LOCK)
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	$(BIN)/python -m compileall -q comms vehicles estimators controllers ground
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/swarmlink run swarm_small

# the unit and whole-scenario tests on both cores (pytest-xdist: single processes, no timing),
# then the integration tests one at a time (each runs a multi-process swarm of its own)
test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 --dist loadgroup tests/unit tests/scenarios
	$(BIN)/python -m pytest -q tests/integration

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

# the generated bad-input test with 20,000 command lines instead of make test's 400 (Hypothesis,
# seeded; about 12 minutes on 2 cores)
fuzz: $(STAMP)
	SWARMLINK_FUZZ_EXAMPLES=20000 $(BIN)/python -m pytest -q -s tests/unit/ground/cli/test_generated_inputs.py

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
	$(BIN)/python benchmarks/bench_formation.py --steps
	$(BIN)/python benchmarks/bench_games.py
	$(BIN)/python benchmarks/bench_rssi_bound.py
	$(BIN)/python benchmarks/bench_gps_denied.py
	$(BIN)/python benchmarks/bench_learning.py
	$(BIN)/python benchmarks/bench_lockstep.py
	$(BIN)/python benchmarks/bench_inbox.py
	$(BIN)/python benchmarks/bench_companion.py
	$(BIN)/python benchmarks/bench_companion.py --api-cost --instructions --duration-s 30
	$(BIN)/python benchmarks/bench_fullstack.py
	$(BIN)/python benchmarks/bench_fullstack.py --sizes 32,64,128,240 --pack 1,16,half --inprocess \
		--duration-s 10 --realtime 64 --realtime-s 120 --spawn-baseline 0 --reference-baseline 0
	$(BIN)/python benchmarks/bench_hosts.py
	$(BIN)/python benchmarks/bench_recorder.py
	$(BIN)/python benchmarks/bench_rerun_columns.py
	$(BIN)/python benchmarks/bench_determinism.py

lint: $(STAMP)
	$(BIN)/ruff check .

# Re-resolve requirements.lock: the newest versions pyproject.toml allows, with their hashes.
# If results change with them, regenerate the stored digests (`make digests`) in the same commit.
lock:
	test -x $(UV) || ($(PY) -m venv $(VENV)/lock-tool && \
		$(VENV)/lock-tool/bin/python -m pip install --quiet uv==$(UV_VERSION))
	$(UV) pip compile pyproject.toml --extra dev --generate-hashes --upgrade --no-header \
		--no-annotate --python-version 3.11 --python-platform x86_64-manylinux_2_28 -o $(LOCK).new
	{ sed -n '1,/^[a-z]/p' $(LOCK) | sed '$$d'; cat $(LOCK).new; } > $(LOCK).tmp
	rm $(LOCK).new && mv $(LOCK).tmp $(LOCK)

# The built-ins' stored digests, for a change that is meant to alter results (say so in its
# commit message)
digests: $(STAMP)
	$(BIN)/python -m tests.scenarios.test_builtin_digests

# The built-ins' digests under every OpenBLAS kernel this CPU runs (by hand: never in tests)
determinism: $(STAMP)
	$(BIN)/python benchmarks/bench_determinism.py

# Regenerate the project MAVLink dialect module from comms/dialect/swarmlink.xml.
dialect: $(STAMP)
	$(BIN)/python -m comms.dialect.generate

clean:  # also numba's kernel caches, which live in __pycache__
	rm -rf $(VENV) runs .pytest_cache
	find . -name __pycache__ -not -path './.venv/*' -prune -exec rm -rf {} +
