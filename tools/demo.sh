#!/usr/bin/env bash
# make demo: runs relazy on its embedded default. Until tools/sim (the simulated robot) lands, the
# demo runs what relazy can already do for real and says so.
set -euo pipefail
BUILD=${1:-build}
echo "relazy demo: the simulated robot (relazy-sim) has not landed yet; showing the binary."
"$BUILD/relazy" --help
"$BUILD/relazy" version
