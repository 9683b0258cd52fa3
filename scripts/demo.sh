#!/usr/bin/env bash
# The main job: set-up (idempotent), then HyQ dropped onto flat ground stands for 10 s
# and takes a 300 N lateral push, through the packaged FMU and MuJoCo.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh
./target/release/hyq run --scene flat --duration 10 --out out/stand
./target/release/hyq run --scene flat --duration 10 --push 3,0,300,0,0.1 --out out/stand_push
