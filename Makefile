# Two commands matter: `make demo` and `make test`. Everything else is a building block.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test lint typecheck unit bench test-browser browser-deps msgs build-deps clean

$(STAMP): pyproject.toml Makefile
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	# mediapipe 0.10.14 ships its .tflite models; --no-deps keeps jax (unused) out.
	$(PY) -m pip install --quiet --no-deps mediapipe==0.10.14
	$(PY) -m pip install --quiet -e '.[dev,ros2,browser,ray]'
	touch $(STAMP)

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests bench
	$(VENV)/bin/ruff format --check src tests bench

typecheck: $(STAMP)
	$(VENV)/bin/mypy

# Two workers, one test file each at a time (module fixtures built once; see
# tests/conftest.py for the session ones): bench/RESULTS.md, "Session 5".
unit: $(STAMP)
	$(VENV)/bin/pytest -q -n 2 --dist loadfile

test: lint typecheck browser-deps msgs unit

demo: $(STAMP) msgs
	$(VENV)/bin/readtheroom demo --out demo_out

bench: $(STAMP)
	$(PY) -m bench

clean:
	rm -rf $(VENV) demo_out build .mypy_cache .ruff_cache .pytest_cache

# The review page is tested in a real browser: Debian's chromium driven by Playwright's
# Python package (never `playwright install`: its browser download fails here). apt runs
# only when /usr/bin/chromium is missing; without root or sudo the browser test skips
# and says why.
browser-deps:
	@test -x /usr/bin/chromium || { \
	  if [ "$$(id -u)" = 0 ]; then SUDO=; elif command -v sudo >/dev/null; then SUDO=sudo; else \
	    echo "make: no root or sudo to install chromium; the browser test will skip"; exit 0; fi; \
	  $$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq chromium chromium-driver >/dev/null; }

test-browser: $(STAMP) browser-deps
	$(VENV)/bin/pytest -q -m browser

# The ROS interface packages in msgs/ (readtheroom_msgs, the ROS4HRI hri_msgs subset,
# zed_msgs), generated with the rosidl generators from PyPI and installed into the venv
# (docs/ros2.md). No ROS installation. A build is cached in ~/.cache/readtheroom/msgs
# (msgs/build.sh): on a hit it is only copied; on a miss it needs cmake and a C/C++
# compiler, installed with apt when missing (like browser-deps). Rebuilt when a
# definition changes.
MSGS_STAMP := $(VENV)/.msgs-built

msgs: $(MSGS_STAMP)

$(MSGS_STAMP): $(STAMP) msgs/build.sh msgs/cache_key.py msgs/requirements-build.txt $(wildcard msgs/cmake/*.cmake msgs/*/msg/*.msg msgs/*/CMakeLists.txt msgs/*/package.xml)
	$(PY) -m pip install --quiet -r msgs/requirements-build.txt
	@rc=0; msgs/build.sh --cached-only $(VENV) || rc=$$?; \
	if [ $$rc = 3 ]; then \
	  $(MAKE) --no-print-directory build-deps && msgs/build.sh $(VENV) build/msgs; \
	else exit $$rc; fi
	touch $@

build-deps:
	@command -v cmake >/dev/null && command -v c++ >/dev/null || { \
	  if [ "$$(id -u)" = 0 ]; then SUDO=; elif command -v sudo >/dev/null; then SUDO=sudo; else \
	    echo "make: cmake and a C++ compiler are needed to build msgs/ (no root or sudo to install them)"; exit 1; fi; \
	  $$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq cmake g++ >/dev/null; }
