# dwcosim: `make demo` runs the main job, `make test` the whole test suite.
# Both set up what is missing first: Debian's ngspice packages (as root; otherwise
# the exact command is printed) and a virtual environment in .venv.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.dwcosim-installed
DEBIAN_PACKAGES := ngspice libngspice0 libngspice0-dev
OUT ?= report

.PHONY: setup system-deps demo test test-fast netlists references golden benchmarks clean

setup: system-deps $(STAMP)

system-deps:
	@missing=""; for p in $(DEBIAN_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    echo "installing Debian packages:$$missing"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends $$missing; \
	  else \
	    echo "dwcosim needs these Debian packages:$$missing"; \
	    echo "run as root:  apt-get install -y --no-install-recommends$$missing"; \
	    exit 1; \
	  fi; \
	fi

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	@touch $(STAMP)

demo: setup
	$(BIN)/dwcosim demo --out $(OUT)

# The suite runs on TEST_WORKERS processes (pytest-xdist; each test still simulates with one-thread ngspice):
# 2 = the two cores CI has. TEST_WORKERS=0 runs it in one process.
TEST_WORKERS ?= 2
XDIST = $(if $(filter 0,$(TEST_WORKERS)),,-n $(TEST_WORKERS) --dist worksteal)

test: setup
	$(BIN)/python -m pytest $(XDIST)

# The suite without the tests marked slow (long SPICE and subprocess runs); CI runs `make test`.
test-fast: setup
	$(BIN)/python -m pytest -m "not slow" $(XDIST)

# Regenerate the committed netlists (tests fail when they are stale).
netlists: setup
	$(BIN)/dwcosim netlist --all --out netlists

# Regenerate the stored reference metrics of every block (tests/reference/*.json).
references: setup
	$(BIN)/python -m cosim.characterize.regression

# Regenerate the committed golden stream (needs MNIST: $$MNIST_DIR or --mnist).
golden: setup
	$(BIN)/python -m cosim.training.streams --golden

benchmarks: setup
	@for b in benchmarks/bench_*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) build dist *.egg-info .pytest_cache
