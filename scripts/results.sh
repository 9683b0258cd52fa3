#!/usr/bin/env bash
# Regenerates docs/RESULTS.md: reruns every command whose figure the document shows,
# keeps their raw output under out/results/, and renders the tables (scripts/results.py)
# with the plots copied to docs/results/.
#
#   bash scripts/results.sh              # everything (about 15 min on 2 cores)
#   bash scripts/results.sh bench dostep # only these sections, then render again
#
# Sections: machine demo trot stand templates evaluate bench dostep batch, and the opt-in
# studies (Monte-Carlo studies of studies/*.toml, 500 trials x 2 modes each: hours on 2
# cores; TRIALS=N for fewer), studybench (the study speed target: 100 gap trials with the
# CNN, exact map and camera) and swing (about 30 min, trains a network). Timing sections (bench,
# dostep) want an otherwise idle machine.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh
hyq=./target/release/hyq
out=out/results
mkdir -p "$out" docs/results
say() { printf '\033[1m[results]\033[0m %s\n' "$*" >&2; }

machine() {
  say "machine"
  {
    echo "cpu: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//')"
    echo "cores: $(nproc)"
    echo "simd: $(grep -m1 -o -w -E 'avx512f' /proc/cpuinfo || grep -m1 -o -w 'avx2' /proc/cpuinfo || echo none)"
    echo "rustc: $(rustc --version)"
    echo "mujoco: $(.venv/bin/python -c 'import mujoco; print(mujoco.__version__)')"
    echo "fmpy: $(.venv/bin/python -c 'import fmpy; print(fmpy.__version__)')"
  } > "$out/machine.txt"
}

demo() {
  say "demo: the gap course, blind and corrected"
  "$hyq" demo --seeds 10 --out "$out/demo"
  cp "$out/demo/crossed.png" docs/results/demo_crossed.png
  for m in off cnn; do
    [ -f "$out/demo/$m/feet_side.png" ] && cp "$out/demo/$m/feet_side.png" "docs/results/demo_${m}_feet_side.png"
  done
}

trot() {
  say "trot: the blind trot's batches"
  local d="$out/trot"; mkdir -p "$d"
  row() { local name=$1; shift; "$hyq" run "$@" --set correction.mode=0 --out "$d/$name" --json > "$d/$name.json"; echo "$name|$*" >> "$d/index.txt"; }
  rm -f "$d/index.txt"
  row flat_0.5 --scene flat --vx 0.5 --duration 20 --seeds 20
  row flat_0 --scene flat --trot --duration 20 --seeds 10
  for v in 0.25 0.75 1.0; do row "flat_$v" --scene flat --vx "$v" --duration 20 --seeds 10; done
  row flat_yaw --scene flat --vx 0.5 --yaw-rate 0.5 --duration 20 --seeds 10
  row push_500 --scene flat --vx 0.5 --duration 10 --seeds 10 --push 4,0,500,0,0.1
  row step --scene step --vx 0.5 --duration 20 --seeds 20
  row gap --scene gap --vx 0.5 --duration 20 --seeds 20
}

stand() {
  say "stand"
  "$hyq" run --scene flat --duration 10 --json --out "$out/stand" > "$out/stand.json"
  "$hyq" run --scene flat --duration 6 --push 2,0,300,0,0.1 --json --out "$out/stand_push" > "$out/stand_push.json"
  "$hyq" run --scene gap --vx 0.5 --duration 10 --json --out "$out/gap_one" > "$out/gap_one.json"
}

templates() {
  say "templates: generated and labelled by the heuristics"
  "$hyq" templates generate --count 2000 --seed 1 --out "$out/gen.safetensors"
  "$hyq" templates label "$out/gen.safetensors" --json > "$out/label.json"
}

evaluate() {
  say "evaluate: the shipped CNN on the held-out half and on a fresh simulation run"
  "$hyq" evaluate --json > "$out/evaluate.json"
  [ -f "$out/fresh99.safetensors" ] || "$hyq" templates collect --count 3000 --seed 99 --out "$out/fresh99.safetensors"
  "$hyq" evaluate --templates "$out/fresh99.safetensors" --json > "$out/evaluate_fresh99.json"
}

bench() {
  say "bench: evaluators per template, 5 runs"
  rm -f "$out/bench.jsonl"
  for _ in 1 2 3 4 5; do "$hyq" bench --json >> "$out/bench.jsonl"; done
}

dostep() {
  say "dostep: fmi2DoStep through the C ABI"
  cargo bench --quiet -p hyq_vfa --bench do_step 2>/dev/null | grep 'do_step_us' > "$out/dostep.txt"
}

batch() {
  say "batch: seeded trials on a local Dask cluster"
  .venv/bin/python -m hyq_vfa.batch --trials 10 --scene gap --vx 0.5 --duration 15 --correction 1 \
    --dask local --workers 2 --out "$out/batch" --json > "$out/batch.json"
}

studies() {
  # TRIALS=N runs N trials per study instead of the files' 500; --resume goes on from the
  # rows already in out/results/studies/NAME (a killed run loses nothing).
  for s in gap stones stairs mixed; do
    say "studies: $s (studies/$s.toml)"
    mkdir -p "$out/studies"
    "$hyq" study "studies/$s.toml" ${TRIALS:+--trials "$TRIALS"} --out "$out/studies/$s" --resume --json > "$out/studies/$s.json"
    for p in "$out/studies/$s"/success_*.png; do
      [ -f "$p" ] && cp "$p" "docs/results/study_${s}_$(basename "$p")"
    done
  done
}

studybench() {
  # Timing: wants an otherwise idle machine.
  for s in bench bench_camera; do
    say "studybench: $s (studies/$s.toml)"
    mkdir -p "$out/studies"
    rm -rf "$out/studies/$s"
    /usr/bin/time -f %e -o "$out/studies/$s.wall" "$hyq" study "studies/$s.toml" ${TRIALS:+--trials "$TRIALS"} --out "$out/studies/$s" --json > "$out/studies/$s.json"
  done
}

swing() {
  say "swing: the heuristics judging the paper's arc against the flown swing (about 30 min: labels, trains a network)"
  local d="$out/swing"; mkdir -p "$d"
  "$hyq" templates generate --count 2000 --seed 1 --out "$d/bench.safetensors"
  [ -f target/cnn/dataset/test.safetensors ] || "$hyq" evaluate --json > /dev/null
  [ -f "$d/fresh99.safetensors" ] || "$hyq" templates collect --count 3000 --seed 99 --out "$d/fresh99.safetensors"
  for set in bench fresh99; do
    for s in arc flown; do
      "$hyq" templates label "$d/$set.safetensors" --judged-swing "$s" --out "$d/${set}_$s.safetensors" --json > /dev/null
    done
    .venv/bin/python scripts/label_diff.py "$d/${set}_arc.safetensors" "$d/${set}_flown.safetensors" > "$d/diff_$set.json"
  done
  "$hyq" templates label target/cnn/dataset/test.safetensors --judged-swing flown --out "$d/heldout_flown.safetensors" --json > /dev/null
  .venv/bin/python scripts/label_diff.py target/cnn/dataset/test.safetensors "$d/heldout_flown.safetensors" > "$d/diff_heldout.json"
  "$hyq" dataset --artificial 40000 --collected target/cnn/collected.safetensors --seed 1 --judged-swing flown --out "$d/ds_flown" --json > "$d/ds_flown.json"
  "$hyq" train --data "$d/ds_flown" --seed 1 --arch g,8k1,8k1,c --epochs 60 --judged-swing flown --out "$d/flown/cnn.safetensors" --json > "$d/train_flown.json"
  "$hyq" evaluate --weights "$d/flown/cnn.safetensors" --data "$d/ds_flown" --json > "$d/eval_flown_heldout.json"
  "$hyq" evaluate --weights "$d/flown/cnn.safetensors" --templates "$d/fresh99.safetensors" --json > "$d/eval_flown_fresh99.json"
  "$hyq" evaluate --templates "$d/fresh99.safetensors" --json > "$d/eval_arc_fresh99.json"
  "$hyq" package --weights "$d/flown/cnn.safetensors" --out "$d/hyq_vfa_flown.fmu" --quiet
  "$hyq" run --scene gap --vx 0.5 --duration 15 --seeds 20 --set correction.mode=0 --json --out "$d/gap_arc_m0" > "$d/gap_arc_m0.json"
  for m in 1 2; do
    "$hyq" run --scene gap --vx 0.5 --duration 15 --seeds 20 --set correction.mode=$m --json --out "$d/gap_arc_m$m" > "$d/gap_arc_m$m.json"
    "$hyq" run --scene gap --vx 0.5 --duration 15 --seeds 20 --set correction.mode=$m --fmu "$d/hyq_vfa_flown.fmu" --json \
      --out "$d/gap_flown_m$m" > "$d/gap_flown_m$m.json"
  done
}

sections=("$@")
[ ${#sections[@]} -gt 0 ] || sections=(machine demo trot stand templates evaluate bench dostep batch)
for s in "${sections[@]}"; do
  case "$s" in
    machine|demo|trot|stand|templates|evaluate|bench|dostep|batch|studies|studybench|swing) "$s" ;;
    *) echo "unknown section: $s" >&2; exit 2 ;;
  esac
done
.venv/bin/python scripts/results.py "$out" > docs/RESULTS.md
say "wrote docs/RESULTS.md"
