#!/usr/bin/env bash
# Every test: set-up (idempotent), the Rust tests (unit and integration, against the
# packaged FMU and the real MuJoCo), then the Python tests (fmpy, mujoco).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh
cargo test --release --workspace
.venv/bin/python -m pytest -q tests/python
