# Two entry points; each bootstraps .venv on a fresh machine.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl

.PHONY: demo test fuzz suite-check lint bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	# The CPU build of torch on this machine's disk must come first, or a CUDA build is pulled in.
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/asp-gym demo

test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 --durations=15

# The fuzz suite with many more (random) examples than the bounded, derandomized run inside `make test`.
# FUZZ_PROFILE=fuzz-ci reproduces the CI run; the example counts are printed per test.
FUZZ_PROFILE ?= fuzz-deep
fuzz: $(STAMP)
	ASP_GYM_FUZZ_PROFILE=$(FUZZ_PROFILE) $(BIN)/python -m pytest -q -n 2 tests/fuzz --hypothesis-show-statistics

# Regenerate every split of the shipped benchmark suites and check them against their committed hashes.
suite-check: $(STAMP)
	ASP_GYM_SUITE_FULL=1 $(BIN)/python -m pytest -q tests/experts/test_experts_suites.py -k full_splits

lint: $(STAMP)
	$(BIN)/ruff check asp_gym experts agents benchmarks tests

bench: $(STAMP)
	$(BIN)/python -m benchmarks.env_throughput

clean:
	rm -rf $(VENV) build *.egg-info
