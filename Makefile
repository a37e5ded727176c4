# hexopt — two commands do everything on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
MODEL  ?= models/paper_hexapod.toml
BUILD  := build/$(basename $(notdir $(MODEL)))
STAMP  := $(VENV)/.installed

.PHONY: demo test test-fast venv solver bench bench-twin bench-walk envelope clean faults calibration

venv: $(STAMP)

# Create the venv and install the package with the simulator and developer extras.
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[sim,dev]'
	touch $(STAMP)

# Generate and compile the C levelling solver into build/<model>/ (native, and armhf when
# the cross compiler is installed).
solver: $(STAMP)
	$(PY) -m hexopt.codegen $(MODEL) -o $(BUILD)

# The builder's flow on the twin of the robot as built (build seed 0): calibrate once (the
# file is kept in build/<model>/ and remade only when the model file changes), then level
# with it at the paper's Fig. 7 placement (remade when the model file or the calibration's code
# changes).
CALIBRATION := $(BUILD)/calibration.toml

calibration: $(CALIBRATION)

$(CALIBRATION): $(MODEL) $(STAMP) $(wildcard hexopt/calibration/*.py) hexopt/sim/calibrate.py hexopt/sim/stand.py hexopt/sim/as_built.py
	@mkdir -p $(BUILD)
	$(PY) -m hexopt calibrate --sim --build-seed 0 -o $@ --json $(BUILD)/calibration.json

# The run is also written as MCAP (ROS 2 messages: Foxglove, ros2 bag) and, where MuJoCo's
# offscreen renderer works (EGL or OSMesa), as a video; where it does not, one line says what
# to install and the demo goes on without it.
demo: solver $(CALIBRATION)
	@if $(PY) -m hexopt.sim.video --check >/dev/null 2>$(BUILD)/video_check.txt; then \
	  video="--video $(BUILD)/demo.mp4"; \
	else \
	  video=""; echo "make demo: no video: $$(cat $(BUILD)/video_check.txt)"; \
	fi; \
	echo "$(PY) -m hexopt level --sim --calibration $(CALIBRATION) --plot $(BUILD)/demo.png --log $(BUILD)/demo.csv --summary $(BUILD)/demo.json --mcap $(BUILD)/demo.mcap $$video"; \
	$(PY) -m hexopt level --sim --calibration $(CALIBRATION) --plot $(BUILD)/demo.png --log $(BUILD)/demo.csv --summary $(BUILD)/demo.json --mcap $(BUILD)/demo.mcap $$video

test: solver
	$(PY) -m pytest -q -n auto

# The unit layer and the repository's own checks (tests/unit/, tests/docs/, markers set by
# directory in tests/conftest.py), without the tests marked slow, on every core (pytest-xdist):
# 36 s on the project's 2-core machine, idle (60 s on one core). `make test` runs everything
# (the emulators, the twin, onboard, cross, notebooks and the slow tests too), on every core.
test-fast: solver
	$(PY) -m pytest -q -n auto -m "(unit or docs) and not slow" tests/unit tests/docs

bench: solver
	$(PY) -m hexopt bench $(MODEL) --json $(BUILD)/bench.json

envelope: $(STAMP)
	$(PY) -m hexopt envelope $(MODEL) --json $(BUILD)/envelope.json --plot $(BUILD)/envelope.png

clean:
	rm -rf build

# The three robots side by side (as drawn, as built uncalibrated, as built calibrated; each
# build seed calibrated once and cached in build/<model>/calibration_build<N>.toml).
bench-twin: solver
	$(PY) -m hexopt twin-bench --yaws 20 --build-seeds 0-4 --jobs 2 --json $(BUILD)/twin_bench.json

# The walking benchmark: 1 m walks up, across and down 5 deg, the ramp, 7.6 deg,
# as built calibrated and as drawn; the control loop's tick cost.
bench-walk: $(STAMP)
	$(PY) -m hexopt walk-bench --jobs 2 --json $(BUILD)/walk_bench.json

# The fault matrix on the twin: every --fault of `hexopt level --sim --list-faults`
# on the robot as drawn and as built, and the bad-input cases, one row each (fault, robot,
# expected, observed, pass), then "N passed, M failed". Exit 1 if a row fails.
faults: solver
	$(PY) -m hexopt.bench.fault_matrix
