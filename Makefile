# relazy: two commands on a fresh Debian 12 machine (both install missing packages first):
#   make demo   build and run relazy on its embedded default
#   make test   build and run every test
#   make vcan-test  the SocketCAN tests in a qemu VM with Debian's kernel (tools/vm/vcan-test.sh)
# and `sudo make install` puts relazy on a robot as a systemd service (tools/systemd/).
BUILD ?= build
JOBS ?= 2
CMAKE_FLAGS ?=

.PHONY: all deps configure build test vcan-test demo experiment bench fuzz tsan asan clean format install
PREFIX ?= /usr/local
DESTDIR ?=

all: build

deps:
	@bash tools/install-deps.sh

configure: deps
	@cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=RelWithDebInfo $(CMAKE_FLAGS) >/dev/null

build: configure
	@cmake --build $(BUILD) -j$(JOBS)

# In CI (CI=true) the ThreadSanitizer build and its suites run after the tests (make tsan).
test: build
	@cd $(BUILD) && ctest --output-on-failure -j$(JOBS) --timeout 600
	@if [ "$$CI" = true ]; then bash tools/sanitize/run.sh thread; fi

# Builds only what the VM runs (the SocketCAN suites, relazy, the motor bench), then boots it.
vcan-test: configure
	@cmake --build $(BUILD) -j$(JOBS) --target test_hal_can test_vcan relazy motor_bench
	@bash tools/vm/vcan-test.sh $(BUILD)

demo: build
	@bash tools/demo.sh $(BUILD)

# The paper's experiment on the simulated robot, in real time (on its 350 m route ~2.5 h with the
# baselines, ~1.6 h with EXP_BASELINE=0; EXP_SCENARIO, EXP_FULL, ... as tools/experiment/run.sh says).
experiment: build
	@bash tools/experiment/run.sh $(BUILD)

bench: build
	@bash tools/bench/run-all.sh $(BUILD)

fuzz: deps
	@bash tests/fuzz/run.sh

# Sanitizer builds (tools/sanitize/run.sh): the threaded suites and the hardware-in-the-loop tests,
# whose relazy and relazy-sim are instrumented too, under ThreadSanitizer (build-tsan) or
# AddressSanitizer + UBSan (build-asan).
tsan: deps
	@bash tools/sanitize/run.sh thread
asan: deps
	@bash tools/sanitize/run.sh address

format:
	@clang-format -i $$(git ls-files '*.cpp' '*.hpp')

# The binary, the unit, the service user (sysusers.d) and an example configuration; an existing
# /etc/relazy/robot.yaml is kept. Without DESTDIR it also creates the user and reloads systemd.
install: build
	install -D -m 0755 $(BUILD)/relazy $(DESTDIR)$(PREFIX)/bin/relazy
	install -D -m 0644 tools/systemd/relazy.service $(DESTDIR)/etc/systemd/system/relazy.service
	install -D -m 0644 tools/systemd/relazy.sysusers $(DESTDIR)/usr/lib/sysusers.d/relazy.conf
	install -D -m 0644 README.md $(DESTDIR)$(PREFIX)/share/doc/relazy/README.md
	install -d -m 0750 $(DESTDIR)/etc/relazy
	install -m 0640 config/grizzly.yaml $(DESTDIR)/etc/relazy/robot.yaml.example
	@[ -e $(DESTDIR)/etc/relazy/robot.yaml ] || install -m 0640 config/grizzly.yaml $(DESTDIR)/etc/relazy/robot.yaml
	@if [ -z "$(DESTDIR)" ]; then \
	  if command -v systemd-sysusers >/dev/null; then systemd-sysusers /usr/lib/sysusers.d/relazy.conf; \
	  else id relazy >/dev/null 2>&1 || useradd --system --no-create-home --home-dir /var/lib/relazy \
	    --shell /usr/sbin/nologin --user-group relazy; fi; \
	  chgrp relazy /etc/relazy /etc/relazy/robot.yaml /etc/relazy/robot.yaml.example; \
	  if [ -d /run/systemd/system ]; then systemctl daemon-reload; fi; \
	  echo "relazy installed: edit /etc/relazy/robot.yaml, then systemctl enable --now relazy"; \
	fi

clean:
	rm -rf $(BUILD)
