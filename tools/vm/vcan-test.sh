#!/usr/bin/env bash
# vcan-test.sh BUILD_DIR: the SocketCAN tests on a real Linux CAN stack, in a qemu VM.
#
# This machine's kernel has no AF_CAN, so the SocketCAN backend cannot run here. This boots
# Debian's own kernel (linux-image-amd64, fetched and extracted by fetch-kernel.sh, never
# installed) under qemu with software emulation (TCG, no /dev/kvm needed) on a busybox
# initramfs that loads can, can-raw, can-dev and vcan. The host's /usr, the source tree and
# BUILD_DIR are shared read-only over virtio-9p at the same paths, so the guest runs the very
# binaries built here with the host's shared libraries and tools (ip, tc, cansend, candump).
# The guest creates vcan0 and vcan1, runs tools/vm/guest-tests.sh (the SocketCAN suites, one
# process per test, reported like ctest; then the motor bench over vcan) and powers off.
#
# Exit status: 0 all tests passed; 1 a test failed or was skipped, or the VM did not boot or
# did not finish; 77 qemu is not installed (ctest reports that as a skip, saying why).
# Environment: RELAZY_VM_CACHE (kernel cache, default ~/.cache/relazy/vm), RELAZY_VM_TIMEOUT
# (seconds, default 420), RELAZY_VM_SMP (vCPUs, default 2), RELAZY_VM_BENCH (0 skips the bench),
# RELAZY_VM_FILTER (a glob on Suite.Test names, default '*'), RELAZY_VM_SCRIPT (a script to
# run in the VM instead of guest-tests.sh, for investigating).
set -euo pipefail

build=$(cd "${1:?usage: vcan-test.sh BUILD_DIR}" && pwd -P)
src=$(cd "$(dirname "$0")/../.." && pwd -P)
cache=${RELAZY_VM_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/relazy/vm}
timeout_s=${RELAZY_VM_TIMEOUT:-420}
smp=${RELAZY_VM_SMP:-2}

say() { echo "vcan-test: $*"; }

qemu=$(command -v qemu-system-x86_64 || true)
if [ -z "$qemu" ]; then
  say "qemu-system-x86_64 is not installed (apt-get install qemu-system-x86, or make deps):"
  say "the SocketCAN tests did NOT run"
  exit 77
fi
busybox=/bin/busybox
if ! dpkg-query -W -f='${Status}' busybox-static 2>/dev/null | grep -q "install ok installed"; then
  say "busybox-static is not installed (the VM's init needs a static busybox): make deps"
  exit 1
fi
for b in test_hal_can test_vcan relazy; do
  [ -x "$build/$b" ] || { say "$build/$b is not built (make vcan-test builds it)"; exit 1; }
done

kdir=$("$src/tools/vm/fetch-kernel.sh" "$cache") || { say "cannot fetch Debian's kernel"; exit 1; }
vmlinuz=$(ls "$kdir"/boot/vmlinuz-* | head -1)
kver=${vmlinuz##*/vmlinuz-}
mods="$kdir/lib/modules/$kver"

vm="$build/vm"
root="$vm/initramfs"
out="$vm/out"
rm -rf "$root" "$out"
mkdir -p "$root"/{busybox,modules,etc,proc,sys,dev,tmp,usr,out,run} "$out"
cp "$busybox" "$root/busybox/busybox"  # the init installs its applet links in the guest
# Debian's merged /usr: the host's /usr (mounted in the guest) provides /bin, /sbin and /lib.
for d in bin sbin lib lib64; do ln -s "usr/$d" "$root/$d"; done
# What the host's dynamic loader reads outside /usr: its cache and the alternatives links
# (liblapack.so.3 and others resolve through /etc/alternatives).
cp /etc/ld.so.cache "$root/etc/" 2>/dev/null || true
cp -a /etc/alternatives "$root/etc/" 2>/dev/null || true
echo "root:x:0:0:root:/root:/bin/sh" >"$root/etc/passwd"
echo "root:x:0:" >"$root/etc/group"

# Modules, dependencies first (read from each module's .modinfo; the package has no
# modules.dep because depmod never ran). The CAN stack in the order can, can-raw, can-dev,
# vcan; sch_tbf gives the full-tx-queue test a queue that fills.
declare -A ko_path=() loaded=()
while read -r rel; do
  n=${rel##*/}
  n=${n%.ko}
  ko_path[${n//-/_}]="$mods/$rel"
done <"$mods/modules.order"
order=()
add_module() {
  local key=${1//-/_}
  [ -n "${loaded[$key]:-}" ] && return 0
  local p=${ko_path[$key]:-}
  if [ -z "$p" ]; then
    grep -q "/${1}.ko$\|/${1//_/-}.ko$" "$mods/modules.builtin" && return 0
    say "kernel $kver has no module $1"
    exit 1
  fi
  loaded[$key]=1
  local deps
  deps=$(tr '\0' '\n' <"$p" | sed -n 's/^depends=//p' | head -1)
  local d
  for d in ${deps//,/ }; do add_module "$d"; done
  cp "$p" "$root/modules/"
  order+=("${p##*/}")
}
for m in virtio_pci 9pnet_virtio 9p can can-raw can-dev vcan sch_tbf; do add_module "$m"; done
printf '%s\n' "${order[@]}" >"$root/modules.list"
cp "$src/tools/vm/guest-init.sh" "$root/init"
chmod +x "$root/init"
{
  echo "SRC=$src"
  echo "BUILD=$build"
  echo "BENCH=${RELAZY_VM_BENCH:-1}"
  echo "FILTER='${RELAZY_VM_FILTER:-*}'"
  printf 'GUEST_SCRIPT=%q\n' "${RELAZY_VM_SCRIPT:-$src/tools/vm/guest-tests.sh}"
} >"$root/vm.conf"
share() {  # tag path ro|rw
  local ro=""
  [ "$3" = ro ] && ro=",readonly=on"
  echo "-fsdev local,id=$1,path=$2,security_model=none$ro -device virtio-9p-pci,fsdev=$1,mount_tag=$1"
}
shares="$(share usr /usr ro) $(share src "$src" ro) $(share out "$out" rw)"
build_share=0
case "$build/" in
  "$src"/*) ;;
  *) shares="$shares $(share build "$build" ro)" build_share=1 ;;
esac
echo "BUILD_SHARE=$build_share" >>"$root/vm.conf"
(cd "$root" && find . | cpio -o -H newc --quiet) >"$vm/initramfs.cpio"

say "booting $kver under $(basename "$qemu") (TCG, $smp vCPU) with $src shared"
t0=$(date +%s.%N)
set +e
# shellcheck disable=SC2086
timeout "$timeout_s" "$qemu" -machine pc -accel tcg,thread=multi -cpu "${RELAZY_VM_CPU:-max}" -smp "$smp" -m 1024 \
  -display none -monitor none -serial stdio -no-reboot -nodefaults \
  -kernel "$vmlinuz" -initrd "$vm/initramfs.cpio" \
  -append "console=ttyS0 loglevel=3 panic=-1 rdinit=/init" \
  $shares </dev/null 2>&1 | tee "$vm/console.log"
qrc=${PIPESTATUS[0]}
set -e
t1=$(date +%s.%N)
wall=$(awk -v a="$t0" -v b="$t1" 'BEGIN {printf "%.1f", b - a}')

if [ "$qrc" = 124 ]; then
  say "the VM did not finish within ${timeout_s} s (console: $vm/console.log)"
  exit 1
fi
if [ ! -f "$out/boot_s" ]; then
  say "the VM did not boot to the tests (qemu exit $qrc; console: $vm/console.log)"
  exit 1
fi
if [ ! -f "$out/rc" ]; then
  say "the tests did not finish in the VM (qemu exit $qrc; console: $vm/console.log)"
  exit 1
fi
say "wall ${wall} s: guest booted to the tests in $(cat "$out/boot_s") s, tests took $(cat "$out/tests_s") s;" \
  "$(cat "$out/summary")"
exit "$(cat "$out/rc")"
