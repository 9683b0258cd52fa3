#!/usr/bin/env bash
# The README's architecture table: the layer kinds compared at an equal small budget
# (8,000 training templates of the shipped dataset, 5 epochs, threshold 0.5), then every
# row evaluated on the whole held-out half and timed by `hyq bench` (one core).
# Needs the shipped dataset (models/cnn/README.md, "Provenance"); about 20 minutes.
source "$(dirname "$0")/cnn_table.sh"
out=target/cnn/architectures
mkdir -p "$out"
small=(16,16d2,16d4,c 8,8d2,8d4,c 16k1,m8,16k1,c g,16k1,16k1,c g,16k1,m8,16k1,c)
rows=()
for arch in "${small[@]}"; do
  dir=target/cnn/y_${arch//,/_}
  if [ ! -f "$dir/cnn.safetensors" ]; then
    "$hyq" train --data "$data" --seed 1 --arch "$arch" --epochs 5 --limit 8000 --threshold 0.5 --live 0 --tune 0 --out "$dir/cnn.safetensors"
  fi
  rows+=("$arch (8k train, 5 epochs)|$dir/cnn.safetensors")
done
git show cab26af:models/cnn/cnn.safetensors > "$out/previous_16_16d2_16d4.safetensors"
rows+=("16,16d2,16d4 previous shipped (21k train, 22 epochs)|$out/previous_16_16d2_16d4.safetensors")
git show b5b9e1a:models/cnn/cnn.safetensors > "$out/previous_16k1_m8_16k1_c.safetensors"
rows+=("16k1,m8,16k1,c previous shipped (21k train, 36 epochs, 32 live offsets)|$out/previous_16k1_m8_16k1_c.safetensors")
rows+=("shipped (21k train, the full recipe)|models/cnn/cnn.safetensors")
echo "| arch | MACs | CNN median us | CNN p99 us | optimal % | safe % |"
echo "|---|---|---|---|---|---|"
for row in "${rows[@]}"; do
  name=${row%%|*}; w=${row#*|}; tag=$(basename "$(dirname "$w")")_$(basename "$w" .safetensors)
  cnn_row "$name" "$w" "$tag" "$out" short
done
