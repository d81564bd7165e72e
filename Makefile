# The two set-up commands a user needs: `make demo` and `make test` (`make quick`: the fast tier).
# Each does its whole set-up on a fresh machine (a virtualenv in .venv with the package).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUT    ?= report

.PHONY: demo test quick venv avr browser clean

venv: $(STAMP)

# The AVR toolchain and simavr (Debian packages) for the firmware and its simulated MCU.
AVR_OK = command -v avr-gcc >/dev/null && test -f /usr/lib/avr/include/avr/io.h \
         && test -f /usr/include/simavr/sim_avr.h && test -f /usr/include/simavr/avr_adc.h
avr:
	@$(AVR_OK) || { echo "installing gcc-avr avr-libc simavr libsimavr-dev"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq gcc-avr avr-libc simavr libsimavr-dev >/dev/null; }
	@$(AVR_OK) || { echo "the AVR toolchain or simavr is still missing" >&2; exit 1; }
	$(MAKE) -s -C firmware
	$(MAKE) -s -C firmware/sim

# Debian's Chromium, headless: the study report's test looks at the page as a reader would.
browser:
	@command -v chromium >/dev/null || { echo "installing chromium (headless, for the report test)"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq \
	    --no-install-recommends chromium >/dev/null || \
	  echo "chromium could not be installed: the report's browser check will skip" >&2; }

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

# The blob detector's numba kernels, compiled once into their cache (~20 s on 2 cores), so
# that neither the demo nor each test process compiles them on its first frame.
KERNELS := $(VENV)/.kernels
$(KERNELS): $(STAMP) mpc_landing/vision/kernels.py mpc_landing/vision/fitting.py
	$(PY) -m mpc_landing.vision.kernels
	touch $(KERNELS)

demo: $(KERNELS) avr
	@mkdir -p $(OUT)
	$(VENV)/bin/mpc-landing land --scenario moving --heliport firmware --plot $(OUT)/landing.png
	$(VENV)/bin/mpc-landing reproduce --out $(OUT)
	@echo "Landing figure: $(OUT)/landing.png   Report: $(OUT)/REPORT.md"

# Two processes, one test file each at a time (--dist loadfile: a file's module fixtures and
# its loopback addresses stay in one process).  `make test` is the full suite CI runs;
# `make quick` leaves out the slow kinds (pyproject.toml's markers).
PYTEST := $(PY) -m pytest -q -n 2 --dist loadfile
SLOW   := rehearsal or simavr or pool or study or photos or sitl or stats or benchmarks

test: $(KERNELS) avr browser
	$(PYTEST)

quick: $(KERNELS) avr
	$(PYTEST) -m "not ($(SLOW))"

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache test-output
	$(MAKE) -s -C firmware clean
	$(MAKE) -s -C firmware/sim clean
