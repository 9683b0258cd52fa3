#!/usr/bin/env bash
# The trot's acceptance runs (issue 3), blind (correction off), each a seeded batch; prints a markdown table
# and leaves per-run rows and plots under out/trot/.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh
hyq=./target/release/hyq
out=out/trot
mkdir -p "$out"
row() { # name, then hyq run arguments
  local name=$1; shift
  "$hyq" run "$@" --set correction.mode=0 --out "$out/$name" --json > "$out/$name.json"
  python3 - "$name" "$out/$name.json" "$*" <<'PY'
import json, sys
name, path, args = sys.argv[1], sys.argv[2], sys.argv[3]
d = json.load(open(path))
crossed = "-" if d["crossed"] is None else f'{d["crossed"]}/{d["runs"]}'
print(f'| `hyq run {args}` | {d["runs"] - d["falls"]}/{d["runs"]} | {crossed} | {d["speed_mean"]:.3f} | '
      f'{d["speed_error_max_pct"]:.1f} | {d["drift_max"]:.3f} | {d["trunk_height_dev_max"]:.3f} | '
      f'{d["roll_max_deg"]:.2f} | {d["pitch_max_deg"]:.2f} |')
PY
}
echo "| command | no fall | crossed | speed mean (m/s) | speed error max (%) | drift max (m/s) | height dev max (m) | roll max (deg) | pitch max (deg) |"
echo "|---|---|---|---|---|---|---|---|---|"
row flat_0.5 --scene flat --vx 0.5 --duration 20 --seeds 20
row flat_0 --scene flat --trot --duration 20 --seeds 10
for v in 0.25 0.75 1.0; do row "flat_$v" --scene flat --vx "$v" --duration 20 --seeds 10; done
row flat_yaw --scene flat --vx 0.5 --yaw-rate 0.5 --duration 20 --seeds 10
row push_500 --scene flat --vx 0.5 --duration 10 --seeds 10 --push 4,0,500,0,0.1
row step --scene step --vx 0.5 --duration 20 --seeds 20
row gap --scene gap --vx 0.5 --duration 20 --seeds 20
