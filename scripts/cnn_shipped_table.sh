#!/usr/bin/env bash
# The README's table of the fully trained networks: the shipped file and the ones shipped
# before it (from git history), each evaluated on the whole held-out half and timed by
# `hyq bench` (one core; the choice as the FMU makes it, and from all 225 cells' scores).
# Needs the shipped dataset (models/cnn/README.md, "Provenance"); a few minutes.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
hyq=./target/release/hyq
data=target/cnn/ds_mix50
out=target/cnn/shipped_table
mkdir -p "$out"
rows=("g,8k1,8k1,c shipped (60 epochs)|models/cnn/cnn.safetensors")
for spec in "ad2363b|g,16k1,16k1,c (60 epochs)" "3f988ad|g,32k1,32k1,c (40 epochs)" "b5b9e1a|16k1,m8,16k1,c (36 epochs, 32 live offsets)" "cab26af|16,16d2,16d4 (22 epochs)"; do
  commit=${spec%%|*}
  git show "$commit:models/cnn/cnn.safetensors" > "$out/$commit.safetensors"
  rows+=("${spec#*|}, shipped at $commit|$out/$commit.safetensors")
done
echo "| arch | MACs | choice median us | choice p99 us | all cells median us | all cells p99 us | optimal % | safe % |"
echo "|---|---|---|---|---|---|---|---|"
for row in "${rows[@]}"; do
  name=${row%%|*}; w=${row#*|}; tag=$(basename "$w" .safetensors)
  "$hyq" evaluate --weights "$w" --data "$data" --json > "$out/$tag.eval.json" 2> "$out/$tag.eval.log"
  taskset -c 1 "$hyq" bench --weights "$w" --json 2> /dev/null | tail -1 > "$out/$tag.bench.json"
  python3 - "$name" "$out/$tag.eval.json" "$out/$tag.bench.json" <<'PY'
import json, sys
name, e, b = sys.argv[1], json.load(open(sys.argv[2])), json.load(open(sys.argv[3]))
print(f"| {name} | {b['cnn_macs']:,} | {b['cnn_us_median']:.1f} | {b['cnn_us_p99']:.1f} | {b['cnn_all_cells_us_median']:.1f} | {b['cnn_all_cells_us_p99']:.1f} | {e['optimal_pct']:.2f} | {e['safe_pct']:.2f} |")
PY
done
