# companiond: set-up and the two everyday jobs.
#   make sitl   set up, then fly the default SITL scenario (the project's main job)
#   make test   set up, then lint, type-check and run the test suite
#   make fuzz   long fuzz runs of the input parsers (atheris; FUZZ_SECONDS per target, default 60)
PY      ?= python3
VENV    ?= .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed

.PHONY: setup sysdeps sitl test lint typecheck pytest fuzz clean

# open3d's wheel links against libusb and libgomp (Debian packages); install them when missing.
# python-evdev (the rc extra) has no wheel: it builds against the kernel's input headers with gcc.
sysdeps:
	@if ! ldconfig -p | grep -q 'libusb-1.0.so.0' || ! ldconfig -p | grep -q 'libgomp.so.1'; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0 libgomp1; \
	  else \
	    echo "missing libusb-1.0-0/libgomp1: run 'sudo apt-get install libusb-1.0-0 libgomp1'" >&2; exit 1; \
	  fi; \
	fi
	@if [ ! -f /usr/include/linux/input.h ] || ! command -v gcc >/dev/null; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq linux-libc-dev gcc; \
	  else \
	    echo "missing linux-libc-dev/gcc: run 'sudo apt-get install linux-libc-dev gcc'" >&2; exit 1; \
	  fi; \
	fi

$(STAMP): pyproject.toml
	$(MAKE) sysdeps
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[dev,rc,ray,tools,realsense]'
	touch $(STAMP)

setup: $(STAMP)

sitl: setup
	$(BIN)/companiond sitl

lint: setup
	$(BIN)/ruff check companiond tests
	$(BIN)/ruff format --check companiond tests

typecheck: setup
	$(BIN)/mypy

# pytest-xdist: two processes (the project's machines have 2 cores); --dist loadfile keeps each
# test file (its module fixtures, the ArduPilot SITL flights) in one worker. TEST_WORKERS=0 runs
# the suite in this process.
TEST_WORKERS ?= 2
pytest: setup
	$(BIN)/pytest -q -n $(TEST_WORKERS) --dist loadfile

test: lint typecheck pytest

# coverage-guided fuzzing (tests/fuzz): atheris comes from the optional 'fuzz' extra
FUZZ_SECONDS ?= 60
FUZZ_STAMP   := $(VENV)/.fuzz-installed
$(FUZZ_STAMP): $(STAMP)
	$(BIN)/pip install -q -e '.[dev,fuzz]'
	touch $(FUZZ_STAMP)

fuzz: $(FUZZ_STAMP)
	$(BIN)/python -m tests.fuzz.run --seconds $(FUZZ_SECONDS) $(FUZZ_TARGETS)

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
