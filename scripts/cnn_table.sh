# Shared by the README's CNN table scripts (sourced): set-up, and one table row per network
# file, evaluated on the whole held-out half and timed by `hyq bench` on one core.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
hyq=./target/release/hyq
data=target/cnn/ds_mix50

# cnn_row NAME WEIGHTS TAG OUT COLUMNS: COLUMNS "short" (MACs, median, p99, optimal, safe)
# or "full" (also the all-cells timings, and two decimals of accuracy).
cnn_row() {
  local name=$1 w=$2 tag=$3 out=$4 columns=$5
  "$hyq" evaluate --weights "$w" --data "$data" --json > "$out/$tag.eval.json" 2> "$out/$tag.eval.log"
  taskset -c 1 "$hyq" bench --weights "$w" --json 2> /dev/null | tail -1 > "$out/$tag.bench.json"
  python3 - "$name" "$out/$tag.eval.json" "$out/$tag.bench.json" "$columns" <<'PY'
import json, sys
name, e, b, columns = sys.argv[1], json.load(open(sys.argv[2])), json.load(open(sys.argv[3])), sys.argv[4]
if columns == "full":
    print(f"| {name} | {b['cnn_macs']:,} | {b['cnn_us_median']:.1f} | {b['cnn_us_p99']:.1f} | {b['cnn_all_cells_us_median']:.1f} | {b['cnn_all_cells_us_p99']:.1f} | {e['optimal_pct']:.2f} | {e['safe_pct']:.2f} |")
else:
    print(f"| {name} | {b['cnn_macs']:,} | {b['cnn_us_median']:.1f} | {b['cnn_us_p99']:.1f} | {e['optimal_pct']:.1f} | {e['safe_pct']:.1f} |")
PY
}
