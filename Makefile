# SPDX-License-Identifier: BSD-3-Clause
#
# Lodestone: the commands people type. CMake + Ninja build underneath; every target that needs
# packages depends on `deps`, so any target works on a fresh Debian machine.
#
#   make demo       the whole system in simulation on one machine, then the report (build/demo/)
#   make            native build: build/bin/
#   make eval       the paper's evaluation, full sweep: build/eval/eval.json and plots/
#   make test       unit, protocol, interop and end-to-end tests (ASan+UBSan), the unit tests
#                   again as the release build (test-release), the data tests (test-eval),
#                   plus the ARMv6 unit tests under qemu
#   make test-eval  the estimator on the shared recordings: LOBO accuracy, fixed vs double
#   make cross      static ARMv6 binaries for the Pi Zero: build-armv6/bin/
#   make test-armv6 the portable unit tests as ARMv6 code under qemu-arm -cpu arm1176
#   make test-vm    the hardware transports against real kernel drivers: Debian's kernel under
#                   qemu TCG (vcan + ISO-TP, dummy_hcd + f_hid / FunctionFS, hci_vhci + btvirt)
#   make lint       clang-format check + clang-tidy, zero findings
#   make fuzz       libFuzzer targets, FUZZ_SECONDS each (default 60)
#   make bench      benchmarks, results in build/bench/*.json (several minutes; not in make test)
#   make load       50 simulated phones against lodestoned for 10 minutes: build/load/load.json
#   make install    PREFIX (default /usr/local) and DESTDIR honoured
#   make clean      build outputs (keeps the downloaded toolchain); distclean: everything

SHELL := /bin/bash
.SHELLFLAGS := -euo pipefail -c
.DEFAULT_GOAL := all

BUILD        := build
SAN          := $(BUILD)/san
FUZZ_DIR     := $(BUILD)/fuzz
ARMV6        := build-armv6
TOOLS        := $(BUILD)/tools
PREFIX       ?= /usr/local
DESTDIR      ?=
FUZZ_SECONDS ?= 60
LOAD_PHONES  ?= 50
LOAD_SECONDS ?= 600
JOBS         ?= $(shell nproc)

NANOPB_SRC   := $(abspath $(TOOLS)/src/nanopb)
ARMV6_ROOT   := $(abspath $(ARMV6)/sysroot)
ZIG_BIN      := $(abspath $(TOOLS)/zig/bin)
CMAKE_COMMON := -G Ninja -Wno-dev -DLODESTONE_NANOPB_SRC=$(NANOPB_SRC)

# configure DIR ARGS: run CMake once; afterwards Ninja re-runs it when CMake files change.
# Configure a build tree once, and again whenever its arguments change.
define configure
	@args='$(CMAKE_COMMON) $(2)'; \
	if [ ! -f $(1)/build.ninja ] || [ "$$(cat $(1)/.configure-args 2>/dev/null)" != "$$args" ]; then \
		echo "cmake: configuring $(1)"; \
		cmake -S . -B $(1) $$args >$(1)/configure.log 2>&1 || \
			{ cat $(1)/configure.log; exit 1; }; \
		echo "$$args" >$(1)/.configure-args; \
	fi
endef

.PHONY: all deps sources test test-native test-release test-eval test-vm cross test-armv6 lint format fuzz \
	bench load install clean distclean demo eval

all: deps sources
	@mkdir -p $(BUILD)
	$(call configure,$(BUILD),-DCMAKE_BUILD_TYPE=RelWithDebInfo)
	@cmake --build $(BUILD) -j $(JOBS)

deps:
	@scripts/deps.sh

# --- simulation --------------------------------------------------------------------------------

demo: all
	@$(BUILD)/bin/lodestone demo --out $(BUILD)/demo

EVAL_SEEDS ?= 10
eval: all
	@mkdir -p $(BUILD)/eval
	@$(BUILD)/bin/lodestone eval --scenario all --seeds $(EVAL_SEEDS) \
		--json $(BUILD)/eval/eval.json --plots $(BUILD)/eval/plots

sources: deps
	@scripts/debian-source.sh $(TOOLS) nanopb

# --- tests -------------------------------------------------------------------------------------

# The ARMv6 build (zig's runtimes, CMocka, libgpiod, the tree: about 6 minutes of both cores on
# a fresh machine) runs in the background at idle priority (SCHED_IDLE, else nice 19) from the
# start: it takes only the CPU that the native trees' tests leave idle, most of all the service
# tests, which wait on simulated walks. Its output is shown when it is joined. (Its own process
# group, to be stopped with the rest on an error, but not its own session: the kernel's
# autogroups would give a new session half the CPU whatever its priority.)
CROSS_LOG := $(BUILD)/cross-background.log
test: deps sources
	@mkdir -p $(BUILD); \
	if chrt --idle 0 true 2>/dev/null; then idle='chrt --idle 0'; else idle='nice -n 19'; fi; \
	echo "make test: building the ARMv6 tree in the background ($$idle; log: $(CROSS_LOG))"; \
	set -m; $$idle $(MAKE) --no-print-directory cross </dev/null >$(CROSS_LOG) 2>&1 & cross=$$!; set +m; \
	trap 'kill -- -$$cross 2>/dev/null || true' EXIT; trap 'exit 130' INT TERM; \
	$(MAKE) --no-print-directory test-native test-release test-eval; \
	echo "make test: joining the ARMv6 build"; \
	if ! wait $$cross; then cat $(CROSS_LOG); echo "make test: the ARMv6 build failed" >&2; exit 1; fi; \
	trap - EXIT; \
	cat $(CROSS_LOG); \
	$(MAKE) --no-print-directory test-armv6 test-vm lint-format
	@echo "make test: all passed"

test-native: deps sources
	@mkdir -p $(SAN)
	$(call configure,$(SAN),-DCMAKE_BUILD_TYPE=Debug -DLODESTONE_SANITIZE=ON)
	@cmake --build $(SAN) -j $(JOBS)
	@cd $(SAN) && ctest --output-on-failure -j $(JOBS) --timeout 900

# The VM rig (test/vm/README.md): about a minute; VM_TIMEOUT bounds it (default 300 s).
test-vm: all
	@test/vm/run.sh $(BUILD)/bin $(BUILD)/vm

# The unit and firmware tests in the release tree as well (about 20 s): optimized code is what
# ships, and timing it changes (a loop that starved its signalfd under -O2) hides under ASan.
test-release: all
	@cd $(BUILD) && ctest --output-on-failure -j $(JOBS) --timeout 300 \
		-L 'unit|firmware|transport|umockdev' -LE 'eval|service|integration'

# Data tests (ctest label eval) in the release tree: the sanitized one would take minutes.
test-eval: all
	@cd $(BUILD) && ctest --output-on-failure -j $(JOBS) -L eval --timeout 300

# --- ARMv6 (Pi Zero) ---------------------------------------------------------------------------

cross: deps
	@scripts/debian-source.sh $(TOOLS) nanopb cmocka
	@scripts/zig-toolchain.sh $(TOOLS)
	@scripts/armv6-cmocka.sh $(TOOLS) $(ARMV6_ROOT)
	@scripts/armv6-libgpiod.sh $(TOOLS) $(ARMV6_ROOT)
	@mkdir -p $(ARMV6)
	$(call configure,$(ARMV6),-DCMAKE_TOOLCHAIN_FILE=$(abspath cmake/armv6-zig.cmake) \
		-DLODESTONE_ZIG_BIN=$(ZIG_BIN) -DLODESTONE_CMOCKA_ROOT=$(ARMV6_ROOT) \
		-DLODESTONE_NATIVE_LODESTONE=$(abspath $(BUILD))/bin/lodestone \
		-DCMAKE_BUILD_TYPE=Release)
	@cmake --build $(ARMV6) -j $(JOBS)
	@for f in $(ARMV6)/bin/*; do \
		readelf -A $$f | grep -q 'Tag_CPU_arch: v6$$' || { echo "$$f is not ARMv6 code"; exit 1; }; \
	done
	@echo "cross: $$(ls $(ARMV6)/bin | wc -l) ARMv6 binaries in $(ARMV6)/bin"

# (the native release build too: the estimator's ARMv6 output is compared with its output)
test-armv6: cross all
	@cd $(ARMV6) && ctest --output-on-failure -j $(JOBS) --timeout 900

# --- quality -----------------------------------------------------------------------------------

SOURCES = $(shell git ls-files '*.c' '*.h' '*.cc' '*.hh' '*.cpp' '*.hpp' 2>/dev/null)

lint-format: deps
	@clang-format --dry-run --Werror $(SOURCES)
	@echo "clang-format: $(words $(SOURCES)) files clean"
	@scripts/check-exec.sh

format: deps
	@clang-format -i $(SOURCES)

lint: lint-format all
	@scripts/tidy.sh $(BUILD) $(JOBS)

fuzz: deps sources
	@mkdir -p $(FUZZ_DIR)
	$(call configure,$(FUZZ_DIR),-DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ \
		-DCMAKE_BUILD_TYPE=RelWithDebInfo -DLODESTONE_FUZZ=ON)
	@cmake --build $(FUZZ_DIR) -j $(JOBS)
	@scripts/fuzz.sh $(FUZZ_DIR) $(FUZZ_SECONDS)

# (the ARMv6 build too: its instruction counts come from qemu)
bench: all cross
	@scripts/bench.sh $(BUILD) $(ARMV6)

# LOAD_PHONES phones (60 Hz VIO, 50 Hz magnetometer, 50 ranges/s, 1,000 particles each) for
# LOAD_SECONDS in real time on loopback: lost/misordered, latency, daemon CPU per phone.
load: all
	@mkdir -p $(BUILD)/load
	@/usr/bin/python3 test/service/test_load.py --build $(BUILD) --source . \
		--work $(BUILD)/load/work --phones $(LOAD_PHONES) --seconds $(LOAD_SECONDS) \
		--json $(BUILD)/load/load.json
	@cat $(BUILD)/load/load.json

# --- install / clean ---------------------------------------------------------------------------

install: all
	@DESTDIR="$(DESTDIR)" cmake --install $(BUILD) --prefix "$(PREFIX)"

clean:
	@rm -rf $(ARMV6)
	@find $(BUILD) -mindepth 1 -maxdepth 1 ! -name tools -exec rm -rf {} + 2>/dev/null || true

distclean:
	@rm -rf $(BUILD) $(ARMV6)
