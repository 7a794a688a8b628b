#!/usr/bin/env bash
# Installs, with apt, every Debian package relazy's build, tests, benchmarks and plots need.
# Idempotent: when all packages are present it does nothing (and needs no root).
set -euo pipefail

PACKAGES=(
  build-essential cmake pkg-config git
  libeigen3-dev          # Eigen: fixed-size linear algebra everywhere
  libopencv-dev          # OpenCV: features, stereo, rectification, image I/O
  libsuitesparse-dev     # SuiteSparse CHOLMOD: sparse backend of the solver
  libgeographiclib-dev   # GeographicLib: UTM projection
  geographiclib-tools    # GeoConvert: independent reference in the UTM tests
  libsqlite3-dev         # SQLite: the map store
  libpng-dev             # PNG: dataset images decoded into the frame pool (hal/camera)
  zlib1g-dev             # ZLIB: CRC-32 of map rows (estimator/map)
  libyaml-cpp-dev        # yaml-cpp: configuration
  libcli11-dev           # CLI11: command line
  libspdlog-dev libfmt-dev  # spdlog/fmt: logging (outside real-time loops)
  libsystemd-dev         # sd_notify / watchdog for the systemd service
  libgtest-dev libgmock-dev googletest  # GoogleTest
  libbenchmark-dev       # Google Benchmark (tools/bench)
  libceres-dev           # Ceres: only the solver benchmark's baseline
  python3-numpy python3-matplotlib  # plotting scripts (Debian's python3)
  rt-tests stress-ng     # tools/latency/measure.sh: cyclictest beside relazy, CPU load
  # make vcan-test (tools/vm): the SocketCAN tests on Debian's kernel in a qemu VM. The kernel
  # package itself is downloaded and extracted by tools/vm/fetch-kernel.sh, never installed.
  qemu-system-x86        # qemu-system-x86_64, software emulation (no /dev/kvm needed)
  busybox-static         # the VM's init and shell before the host's /usr is mounted
  can-utils              # cansend/candump: interoperability with relazy can send/dump
  iproute2               # ip link add vcan0 type vcan, tc (a full tx queue) in the VM
  cpio                   # packs the VM's initramfs
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi

echo "install-deps: missing Debian packages: ${missing[*]}"
if [ "$(id -u)" -ne 0 ]; then
  echo "install-deps: not root; run as root: sudo tools/install-deps.sh" >&2
  echo "install-deps: or install them yourself: apt-get install ${missing[*]}" >&2
  exit 1
fi

export DEBIAN_FRONTEND=noninteractive
# A fresh machine has no package lists; refresh them once before the first install.
if [ -z "$(ls -A /var/lib/apt/lists 2>/dev/null | grep -v -e lock -e partial)" ] || [ "${RELAZY_APT_UPDATE:-0}" = 1 ]; then
  apt-get update -qq
fi
if ! apt-get install -y -qq --no-install-recommends "${missing[@]}"; then
  echo "install-deps: install failed; refreshing package lists and retrying" >&2
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
