#!/usr/bin/env bash
# The main job: set-up (idempotent), then the paper's gap course (15 cm pallet, 10 cm
# gap, 15 cm beam) trotted at 0.5 m/s blind and with foothold correction, seeded runs
# in parallel; prints the result table and writes it with the plots under out/demo/.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh
./target/release/hyq demo --seeds "${SEEDS:-10}" --out out/demo
