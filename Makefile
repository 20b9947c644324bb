# Two commands on a fresh machine: `make run`, then `make test`.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.gravsym-installed

.PHONY: run test bench golden embedded clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

# The main job on a bundled robot: derive, write the model summary, prove it against Pinocchio.
run: $(STAMP)
	$(VENV)/bin/gravsym info elbow3
	$(VENV)/bin/gravsym generate elbow3 -o generated/elbow3
	$(VENV)/bin/gravsym verify elbow3 --samples 1000

test: $(STAMP)
	$(PY) -m pytest -q -n auto

# Regenerate generated/ (the golden files the tests compare byte for byte).
GOLDEN := $(sort $(basename $(notdir $(wildcard robots/*.urdf robots/*.toml)))) panda ur5
golden: $(STAMP)
	rm -rf generated
	for r in $(GOLDEN); do $(VENV)/bin/gravsym generate $$r -o generated/$$r || exit 1; done

bench: $(STAMP)
	$(PY) -m pip install --quiet -e '.[test,bench]'
	$(PY) bench/derive.py
	$(PY) bench/codegen.py

# The C headers on embedded targets: Cortex-M4F code size and stack, ARMv7 under QEMU against NumPy.
# Installs the cross toolchain from Debian's packages when it is missing (needs root and apt-get).
EMBEDDED_TOOLS := arm-none-eabi-gcc arm-linux-gnueabihf-gcc qemu-arm
EMBEDDED_PKGS  := gcc-arm-none-eabi libnewlib-arm-none-eabi gcc-arm-linux-gnueabihf libc6-dev-armhf-cross qemu-user
embedded: $(STAMP)
	@missing=""; for t in $(EMBEDDED_TOOLS); do command -v $$t >/dev/null || missing="$$missing $$t"; done; \
	if [ -n "$$missing" ] || [ ! -f /usr/lib/arm-none-eabi/include/math.h ]; then \
	  echo "installing the cross toolchain ($(EMBEDDED_PKGS))"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $(EMBEDDED_PKGS); \
	fi
	$(PY) bench/embedded.py

clean:
	rm -rf $(VENV) .pytest_cache
