#!/usr/bin/env bash
# fetch-kernel.sh CACHE_DIR: Debian's linux-image-amd64 kernel and modules for the vcan VM,
# downloaded with `apt-get download` (no root needed) and extracted with `dpkg-deb -x` into
# CACHE_DIR/<package>/ — never installed on this machine. Idempotent: a cached extraction is
# reused (RELAZY_VM_REFRESH=1 asks apt for a newer kernel first). Prints the extraction directory
# (it holds boot/vmlinuz-* and lib/modules/*).
set -euo pipefail
cache=${1:?usage: fetch-kernel.sh CACHE_DIR}
mkdir -p "$cache"
if [ "${RELAZY_VM_REFRESH:-0}" != 1 ]; then
  for d in $(ls -1d "$cache"/linux-image-*-amd64 2>/dev/null | sort -V -r); do
    if [ -f "$d/.complete" ]; then
      echo "$d"
      exit 0
    fi
  done
fi
# linux-image-amd64 is a metapackage; the kernel is its linux-image-<abi>-amd64 dependency.
pkg=$(apt-cache depends linux-image-amd64 2>/dev/null | awk '/Depends: linux-image-[0-9]/ {print $2; exit}')
if [ -z "$pkg" ]; then
  # No package lists (fresh machine without apt-get update): use what an earlier run fetched.
  pkg=$(ls -1d "$cache"/linux-image-*-amd64 2>/dev/null | tail -1 | xargs -r basename)
  [ -n "$pkg" ] || { echo "fetch-kernel: apt knows no linux-image-amd64 (run apt-get update)" >&2; exit 1; }
fi
dir="$cache/$pkg"
if [ -f "$dir/.complete" ]; then
  echo "$dir"
  exit 0
fi
tmp=$(mktemp -d "$cache/fetch.XXXXXX")
trap 'rm -rf "$tmp"' EXIT
(cd "$tmp" && apt-get download -q "$pkg" 1>&2)
deb=$(ls "$tmp"/*.deb)
rm -rf "$dir"
mkdir -p "$dir"
dpkg-deb -x "$deb" "$dir"
ls "$dir"/boot/vmlinuz-* >/dev/null
touch "$dir/.complete"
echo "$dir"
