# relazy: two commands on a fresh Debian 12 machine (both install missing packages first):
#   make demo   build and run relazy on its embedded default
#   make test   build and run every test
#   make vcan-test  the SocketCAN tests in a qemu VM with Debian's kernel (tools/vm/vcan-test.sh)
BUILD ?= build
JOBS ?= 2
CMAKE_FLAGS ?=

.PHONY: all deps configure build test vcan-test demo experiment bench fuzz clean format

all: build

deps:
	@bash tools/install-deps.sh

configure: deps
	@cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=RelWithDebInfo $(CMAKE_FLAGS) >/dev/null

build: configure
	@cmake --build $(BUILD) -j$(JOBS)

test: build
	@cd $(BUILD) && ctest --output-on-failure -j$(JOBS) --timeout 600

# Builds only what the VM runs (the SocketCAN suites, relazy, the motor bench), then boots it.
vcan-test: configure
	@cmake --build $(BUILD) -j$(JOBS) --target test_hal_can test_vcan relazy motor_bench
	@bash tools/vm/vcan-test.sh $(BUILD)

demo: build
	@bash tools/demo.sh $(BUILD)

# The paper's experiment on the simulated robot, in real time (~50 min; EXP_SCENARIO, EXP_FULL,
# ... as tools/experiment/run.sh says).
experiment: build
	@bash tools/experiment/run.sh $(BUILD)

bench: build
	@bash tools/bench/run-all.sh $(BUILD)

fuzz: deps
	@bash tests/fuzz/run.sh

format:
	@clang-format -i $$(git ls-files '*.cpp' '*.hpp')

clean:
	rm -rf $(BUILD)
