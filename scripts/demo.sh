#!/usr/bin/env bash
# The main demo (single-particle crushing, paper Sect. 3), set-up included: installs what is missing, builds, and runs the demo into
# results/. Extra arguments go to the fdem command (e.g. --set mesh.h=0.008).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/fdem crush --out results/crush-demo "$@"
