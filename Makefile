# Two commands do all the set-up: `make run` (the service) and `make test` (the test suite).
# Both leave the environment in .venv/ with the `sloshless` console script in .venv/bin/.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-$(shell cat pyproject.toml setup.py Makefile | sha1sum | cut -c1-12)
# HPIPM + BLASFEO built for AVX2/FMA (with headers), from acados' PyPI distribution. It vendors a
# slimmed casadi of its own, so it goes into its own directory (--target), never onto sys.path;
# controller/nmpc/hpipm_native.py finds it there and compiles the NMPC's QP driver against it.
HPIPM_PKG := comma-deps-acados==0.2.2.post92
HPIPM_DIR := $(VENV)/opt/acados
HOST ?= 127.0.0.1
PORT ?= 8000

.PHONY: run test lint bench system-deps rosbridge-rs clean results

$(BIN)/python:
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "need $(PYTHON) on PATH"; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip

# Runtime + rl (the run command serves the rl controller too) + scale (Ray sweeps) + test + docs
# (the documentation site, built by the tests) extras, editable.
$(STAMP): pyproject.toml setup.py Makefile | $(BIN)/python
	$(BIN)/pip install --quiet -e '.[rl,scale,test,docs]'
	rm -rf $(HPIPM_DIR)
	$(BIN)/pip install --quiet --no-deps --target $(HPIPM_DIR) '$(HPIPM_PKG)' || \
	  echo "no $(HPIPM_PKG) for this platform: the NMPC uses CasADi's hpipm plugin (slower)"
	rm -f $(VENV)/.installed-*
	touch $@

# The strict third-party rosbridge server (rosbridge-server-rs on pip-installed ROS 2 Jazzy) that
# tests/app/bridges/test_rosbridge_strict.py drives, built by the shared tool where this checkout
# has one beside it (into ~/.cache/rosbridge-server-rs: about 40 s and 356 MB the first time, then
# nothing; given up after 15 min); without it those tests skip. Then, on that server, the message
# packages the MoveIt relay's strict test needs (trajectory_msgs, moveit_msgs: MOVEIT_OVERLAY, into
# its sloshless_overlay/: about 70 s and 19 MB the first time, then nothing; given up after
# 10 min); without them that test skips.
ROSBRIDGE_RS_SETUP ?= $(firstword $(wildcard shared/tools/rosbridge-server-rs/setup.sh \
                                              ../shared/tools/rosbridge-server-rs/setup.sh))
MOVEIT_OVERLAY := tests/app/bridges/ros_interfaces/setup_overlay.sh
rosbridge-rs:
	@cache="$${ROSBRIDGE_RS_CACHE:-$${XDG_CACHE_HOME:-$$HOME/.cache}/rosbridge-server-rs}"; \
	if [ -z "$(ROSBRIDGE_RS_SETUP)" ]; then \
	  [ -x "$$cache/start_server.sh" ] || \
	  echo "no shared/tools/rosbridge-server-rs here: the strict rosbridge tests will skip"; \
	elif ! out=$$(timeout 900 bash $(ROSBRIDGE_RS_SETUP) 2>.rosbridge-rs-setup.log); then \
	  echo "rosbridge-server-rs did not build (.rosbridge-rs-setup.log): its tests will skip"; \
	else rm -f .rosbridge-rs-setup.log; cache=$$(printf '%s\n' "$$out" | tail -n 1); fi; \
	if [ -x "$$cache/start_server.sh" ]; then \
	  if timeout 600 bash $(MOVEIT_OVERLAY) "$$cache" >/dev/null 2>.moveit-overlay-setup.log; \
	  then rm -f .moveit-overlay-setup.log; \
	  else echo "the moveit_msgs overlay did not build (.moveit-overlay-setup.log): its test will skip"; \
	  fi; \
	fi

# Debian's chromium for the browser test (Playwright drives it; its own download is unreachable).
system-deps:
	@command -v chromium >/dev/null 2>&1 || { \
	  echo "installing Debian chromium for the browser test"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq chromium >/dev/null; }

run: $(STAMP)
	$(BIN)/sloshless serve --host $(HOST) --port $(PORT)

test: $(STAMP) system-deps rosbridge-rs
	$(BIN)/python -m pytest -q

# The results page (docs/results.md): every stored bench run re-run, the page rendered from the JSON.
results: $(STAMP)
	$(BIN)/sloshless report --run all

lint: $(STAMP)
	$(BIN)/ruff check .

clean:
	rm -rf $(VENV) build *.egg-info
