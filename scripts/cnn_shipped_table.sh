#!/usr/bin/env bash
# The README's table of the fully trained networks: the shipped file and the ones shipped
# before it (from git history), each evaluated on the whole held-out half and timed by
# `hyq bench` (one core; the choice as the FMU makes it, and from all 225 cells' scores).
# Needs the shipped dataset (models/cnn/README.md, "Provenance"); a few minutes.
source "$(dirname "$0")/cnn_table.sh"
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
  cnn_row "$name" "$w" "$tag" "$out" full
done
