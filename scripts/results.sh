#!/usr/bin/env bash
# Regenerates docs/RESULTS.md: reruns every command whose figure the document shows,
# keeps their raw output under out/results/, and renders the tables (scripts/results.py)
# with the plots copied to docs/results/.
#
#   bash scripts/results.sh              # the default sections (about 20 min on 2 cores)
#   bash scripts/results.sh bench dostep # only these sections, then render again
#
# Default sections: machine demo trot stand templates evaluate bench dostep batch masters
# camera_figures camera_speed depth_source. Opt-in: camera (about 1 h), camera_start (about 15 min), margin (about 30 min), swing (about 30 min,
# trains a network), heuristics (about 20 min), flipflop (about 45 min per FMU), studies
# (Monte-Carlo studies of studies/*.toml, 500 trials x 2 modes each: hours on 2 cores;
# TRIALS=N for fewer), studybench (the study speed target: 100 gap trials with the CNN,
# exact map and camera) and contact (those gap trials at each contact model, about 3 min).
# Timing sections (bench, dostep, camera_speed, depth_source, studybench, contact) want an
# otherwise idle machine.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh
# HYQ_BIN / HYQ_FMU run a copy of the binary and FMU (so a rebuild cannot change a long run;
# run a copy of this script too: bash reads a script as it runs it).
hyq=${HYQ_BIN:-./target/release/hyq}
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
  # Blind: the map is unused, so the exact one (no camera to simulate).
  row() { local name=$1; shift; "$hyq" run "$@" --set correction.mode=0 --perception exact --out "$d/$name" --json > "$d/$name.json"; echo "$name|$*" >> "$d/index.txt"; }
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
  "$hyq" run --scene flat --duration 10 --perception exact --json --out "$out/stand" > "$out/stand.json"
  "$hyq" run --scene flat --duration 6 --push 2,0,300,0,0.1 --perception exact --json --out "$out/stand_push" > "$out/stand_push.json"
  "$hyq" run --scene gap --vx 0.5 --duration 10 --perception exact --json --out "$out/gap_one" > "$out/gap_one.json"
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
  rm -rf "${out:?}/batch"  # a batch folder resumes; this section measures afresh
  .venv/bin/python -m hyq_vfa.batch --trials 10 --scene gap --vx 0.5 --duration 15 --correction 1 \
    --dask local --workers 2 --out "$out/batch" --json > "$out/batch.json"
}

camera() {
  say "camera: the gap course mapped by the robot's camera, 50 seeds per mode; noise and drift scaled (about 1 h on 2 cores)"
  local d="$out/camera"; mkdir -p "$d"
  # CAMERA_CONFIGS="2,1 1,2" reruns only those (noise,drift) rows; "exact" is the exact map.
  for nd in ${CAMERA_CONFIGS:-exact 1,1 2,1 1,2 2,2 0,1 4,1 1,0 1,4}; do
    if [ "$nd" = exact ]; then
      "$hyq" demo --seeds 50 --no-video --perception exact --out "$d/exact" > "$d/exact.txt"
      continue
    fi
    local n=${nd%,*} k=${nd#*,} modes=heuristic,cnn
    # Without correction the map is unused: 'off' runs once, at the nominal camera.
    [ "$nd" = 1,1 ] && modes=off,heuristic,cnn
    "$hyq" demo --seeds 50 --modes "$modes" --no-video --perception camera --perception-noise "$n" --drift "$k" \
      --out "$d/n${n}_d${k}" > "$d/n${n}_d${k}.txt"
  done
}

camera_figures() {
  say "camera_figures: the map HyQ builds of the gap course, one depth frame, a video per mode (seed 0)"
  local d="$out/camera_figures"; mkdir -p "$d"
  "$hyq" camera --scene gap --x 0 --json --out "$d/depth" > "$d/depth.json"
  cp "$d/depth/depth.png" docs/results/camera_depth.png
  for m in 0 2 1; do
    "$hyq" run --scene gap --vx 0.5 --duration 15 --seed 0 --perception camera --set correction.mode=$m --video --json \
      --out "$d/m$m" > "$d/m$m.json"
    cp "$d/m$m/map_top.png" "docs/results/camera_map_m$m.png"
  done
  cp "$d/m1/video.mp4" docs/results/camera_cnn_seed0.mp4
}

depth_source() {
  say "depth_source: mj_multiRay against MuJoCo's offscreen depth rendering"
  .venv/bin/python scripts/depth_source.py --repeats 50 > "$out/depth_source.json"
}

camera_speed() {
  say "camera_speed: a 10 s gap trial with the exact map and with the camera, 3 runs each (wants an idle machine)"
  local d="$out/camera_speed"; mkdir -p "$d"
  rm -f "$d"/*.jsonl
  for _ in 1 2 3; do
    "$hyq" run --scene gap --vx 0.5 --duration 10 --seed 0 --perception exact --json --out "$d/exact" >> "$d/exact.jsonl"
    "$hyq" run --scene gap --vx 0.5 --duration 10 --seed 0 --perception camera --json --out "$d/camera" >> "$d/camera.jsonl"
  done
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
  # Timing: wants an otherwise idle machine. Three runs of each (this VM's speed varies
  # by tens of percent from minute to minute); the document shows every wall time and the
  # median run's split.
  for s in bench bench_camera; do
    mkdir -p "$out/studies"
    rm -f "$out/studies/$s".run*.json "$out/studies/$s".run*.wall
    for k in 1 2 3; do
      say "studybench: $s (studies/$s.toml), run $k of 3"
      rm -rf "$out/studies/$s"
      /usr/bin/time -f %e -o "$out/studies/$s.run$k.wall" "$hyq" study "studies/$s.toml" ${TRIALS:+--trials "$TRIALS"} --out "$out/studies/$s" --json > "$out/studies/$s.run$k.json"
    done
  done
}

contact() {
  # The contact review: the bench's gap trials with the feet at condim 3, 4 and 6, and 3 with
  # pyramidal cones or impratio 10 and 1 (timing: wants an otherwise idle machine); stairs
  # trials, blind and with the CNN, at condim 6 and 3 and at impratio 10 and 1 (where feet meet edges).
  local d="$out/contact"; mkdir -p "$d"
  for s in contact_condim6 contact_condim4 contact_condim3 contact_condim3_pyramidal contact_condim3_impratio10 \
      contact_condim3_impratio1 contact_stairs_condim6 contact_stairs_condim3 \
      contact_stairs_impratio10 contact_stairs_impratio1; do
    say "contact: $s (studies/$s.toml)"
    rm -rf "${d:?}/$s"
    /usr/bin/time -f %e -o "$d/$s.wall" "$hyq" study "studies/$s.toml" ${TRIALS:+--trials "$TRIALS"} --out "$d/$s" --json > "$d/$s.json"
  done
  say "contact: where MuJoCo's step goes (a logged gap trial replayed, scripts/mujoco_split.py)"
  "$hyq" run --scene gap --vx 0.5 --duration 10 --seed 1000 --perception exact --out "$d/replay" > /dev/null
  .venv/bin/python scripts/mujoco_split.py "$d/replay" --scene models/hyq/scenes/gap.xml > "$d/mujoco_split.json"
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
  "$hyq" run --scene gap --vx 0.5 --duration 15 --seeds 20 --set correction.mode=0 --perception exact --json --out "$d/gap_arc_m0" > "$d/gap_arc_m0.json"
  for m in 1 2; do
    "$hyq" run --scene gap --vx 0.5 --duration 15 --seeds 20 --set correction.mode=$m --perception exact --json --out "$d/gap_arc_m$m" > "$d/gap_arc_m$m.json"
    "$hyq" run --scene gap --vx 0.5 --duration 15 --seeds 20 --set correction.mode=$m --perception exact --fmu "$d/hyq_vfa_flown.fmu" --json \
      --out "$d/gap_flown_m$m" > "$d/gap_flown_m$m.json"
  done
}

# The corrector's hysteresis and safe landing (issue 19): every row run with the FMU of this
# checkout ("after") and, when FLIPFLOP_BEFORE_FMU names one (an FMU built before the change),
# with that one too ("before"; its outputs are kept in out/results/flipflop/before, so later
# renders reuse them); FLIPFLOP_SKIP_AFTER=1 runs only those. FLIPFLOP_ROWS=gap,flat,... runs
# only those rows; rows already run are kept unless FLIPFLOP_REDO=1.
flipflop() {
  say "flipflop: target switches and landing errors, gap 500 seeds, the other shipped scenes 100, camera 50 (about 45 min per FMU on one idle core; the heuristics are the slower)"
  local d="$out/flipflop"; mkdir -p "$d"
  local rows="${FLIPFLOP_ROWS:-gap,flat,step,tilted,camera,camera_noise2}"
  ff_row() {
    local tag=$1 fmu=$2 name=$3; shift 3
    case ",$rows," in *",${name%%_m[0-9]*},"*) ;; *) return 0 ;; esac
    # A row already run is kept (FLIPFLOP_REDO=1 runs it again).
    [ -n "${FLIPFLOP_REDO:-}" ] || [ ! -s "$d/$tag/$name/runs.jsonl" ] || return 0
    mkdir -p "$d/$tag"
    HYQ_FMU="$fmu" "$hyq" run "$@" --no-logs --json --out "$d/$tag/$name" > "$d/$tag/$name.json"
    grep -v "^$name|" "$d/$tag/index.txt" 2>/dev/null > "$d/$tag/index.new" || true
    echo "$name|$*" >> "$d/$tag/index.new"; mv "$d/$tag/index.new" "$d/$tag/index.txt"
  }
  ff_all() {
    # The gap's 500 seeds in batches of 100 (results.py pools them), so that a run cut
    # short keeps what it finished: the CNN's (the default) first, one batch of the
    # heuristics' (three times slower), the other scenes, then the heuristics' other batches.
    local tag=$1 fmu=$2 m first
    gap() { ff_row "$tag" "$fmu" "gap_m$1_$2" --scene gap --vx 0.5 --duration 10 --seeds 100 --seed "$2" --set correction.mode="$1" --perception exact; }
    for first in 1000 1100 1200 1300 1400; do gap 1 $first; done
    gap 2 1000
    for m in 1 2; do
      ff_row "$tag" "$fmu" "camera_m$m" --scene gap --vx 0.5 --duration 10 --seeds 50 --seed 1000 --set correction.mode=$m --perception camera
      ff_row "$tag" "$fmu" "camera_noise2_m$m" --scene gap --vx 0.5 --duration 10 --seeds 50 --seed 1000 --set correction.mode=$m \
        --perception camera --perception-noise 2
    done
    for m in 1 2; do
      ff_row "$tag" "$fmu" "flat_m$m" --scene flat --vx 0.5 --duration 10 --seeds 100 --seed 1000 --set correction.mode=$m --perception exact
      ff_row "$tag" "$fmu" "step_m$m" --scene step --vx 0.5 --duration 10 --seeds 100 --seed 1000 --set correction.mode=$m --perception exact
      ff_row "$tag" "$fmu" "tilted_m$m" --scene tilted --vx 0.5 --duration 10 --seeds 100 --seed 1000 --set correction.mode=$m --perception exact
    done
    for first in 1100 1200 1300 1400; do gap 2 $first; done
  }
  if [ -n "${FLIPFLOP_BEFORE_FMU:-}" ]; then
    ff_all before "$FLIPFLOP_BEFORE_FMU"
    echo "${FLIPFLOP_BEFORE_COMMIT:-unknown}" > "$d/before/commit.txt"
  fi
  [ -n "${FLIPFLOP_SKIP_AFTER:-}" ] || ff_all after "${FLIPFLOP_AFTER_FMU:-$root/target/fmu/hyq_vfa.fmu}"
}

# One row of a section that lists its runs in DIR/index.txt: hyq run ARGS into DIR/NAME.
indexed_run() {
  local d=$1 name=$2; shift 2
  "$hyq" run "$@" --no-logs --json --out "$d/$name" > "$d/$name.json"
  echo "$name|$*" >> "$d/index.txt"
}

camera_start() {
  say "camera_start: the camera's map with the ground the robot starts on assumed and with a cold start, gap 100 seeds, CNN and heuristics, noise x1 and x2 (about 15 min)"
  local d="$out/camera_start"; mkdir -p "$d"; : > "$d/index.txt"
  local start n m
  for start in assumed cold; do
    local extra=()
    [ "$start" = cold ] && extra=(--cold-start)
    for n in 1 2; do
      for m in 1 2; do
        indexed_run "$d" "${start}_n${n}_m${m}" --scene gap --vx 0.5 --duration 10 --seeds 100 --seed 1000 --set "correction.mode=$m" --perception camera --perception-noise "$n" "${extra[@]}"
      done
    done
    # The demo's length (15 s) over other seeds, at the nominal camera.
    for m in 1 2; do
      indexed_run "$d" "${start}_long_m${m}" --scene gap --vx 0.5 --duration 15 --seeds 100 --seed 0 --set "correction.mode=$m" --perception camera "${extra[@]}"
    done
  done
}

margin() {
  say "margin: the controller's safety margin with the camera's map (gap course: 100 seeds at 10 s, noise x1 and x2, 100 at 15 s; margins 4, 5, 6, 8 cm; the exact map at 4 and 6 cm) and on the studies' families at 4 and 6 cm (about 30 min)"
  local d="$out/margin"; mkdir -p "$d"; : > "$d/index.txt"
  local s m n name
  for s in 4 5 6 8; do
    for m in 1 2; do
      for n in 1 2; do
        indexed_run "$d" "camera_n${n}_m${m}_${s}" --scene gap --vx 0.5 --duration 10 --seeds 100 --seed 1000 --set "correction.mode=$m" \
          --set "correction.safety_margin=0.0$s" --perception camera --perception-noise "$n"
      done
      indexed_run "$d" "camera_long_m${m}_${s}" --scene gap --vx 0.5 --duration 15 --seeds 100 --seed 0 --set "correction.mode=$m" \
        --set "correction.safety_margin=0.0$s" --perception camera
    done
  done
  for s in 4 6; do
    for m in 1 2; do
      indexed_run "$d" "exact_n0_m${m}_${s}" --scene gap --vx 0.5 --duration 10 --seeds 100 --seed 1000 --set "correction.mode=$m" \
        --set "correction.safety_margin=0.0$s" --perception exact
    done
  done
  # The shipped studies' families, 100 trials each, with either map at either margin.
  local fam p
  for fam in gap stones stairs mixed; do
    for p in exact camera; do
      for s in 4 6; do
        name="${fam}_${p}_${s}"
        sed -e "s/^name = .*/name = \"$name\"/" -e 's/^trials = .*/trials = 100/' -e 's/^modes = .*/modes = ["cnn", "heuristic"]/' "studies/$fam.toml" > "$d/$name.toml"
        printf '\n[perception]\nmode = "%s"\nsafety_margin = 0.0%s\n' "$p" "$s" >> "$d/$name.toml"
        rm -rf "$d/study_$name"
        "$hyq" study "$d/$name.toml" --out "$d/study_$name" --json > "$d/study_$name.json"
      done
    done
  done
}

masters() {
  say "masters: the gap course at 0.5 m/s with the CNN, the plant FMU and the controller FMU in FMI masters"
  local d="$out/masters"; mkdir -p "$d"
  cut -d' ' -f1-3 /proc/loadavg > "$d/loadavg.txt"
  "$hyq" run --scene gap --vx 0.5 --duration 15 --perception exact --json --out "$d/builtin" > "$d/builtin.json"
  "$hyq" run --scene gap --vx 0.5 --duration 15 --plant fmu --perception exact --json --out "$d/plant_fmu" > "$d/plant_fmu.json"
  .venv/bin/python -m hyq_vfa.cosim --stop-time 15 --json > "$d/libcosim.json"
  .venv/bin/python -m hyq_vfa.cosim --map reals --stop-time 15 --json > "$d/libcosim_reals.json"
  .venv/bin/python -m hyq_vfa.trial_fmu --simulate 15 > "$d/container.json"
  # The container with the map as its 5,123 Reals, for the comparison (built beside the shipped one).
  .venv/bin/python -m hyq_vfa.trial_fmu --map reals --out "$d/hyq_trial_reals.fmu" > /dev/null
  .venv/bin/python -m hyq_vfa.trial_fmu --simulate 15 --out "$d/hyq_trial_reals.fmu" > "$d/container_reals.json"
  .venv/bin/python -m hyq_vfa.closed_loop --scene gap --vx 0.5 --duration 15 --perception exact --json > "$d/python.json"
  # fmpy's SSP master moves every value through Python one call at a time: 10 s (about 7 min).
  .venv/bin/python -m hyq_vfa.ssp --stop-time 10 --json > "$d/fmpy_ssp.json"
  cut -d' ' -f1-3 /proc/loadavg >> "$d/loadavg.txt"
}

heuristics() {
  say "heuristics: the fast exact heuristics against the reference, and what the CNN still buys (about 20 min)"
  local d="$out/heuristics"; mkdir -p "$d"
  local collected=target/cnn/collected.safetensors
  [ -f "$collected" ] || "$hyq" templates collect --count 6000 --seed 2 --out "$collected"
  # Every cell, criterion by criterion: 7 x 14,000 generated (the default mix and each kind alone) + 6,000 collected.
  # A difference fails the command; the section goes on and the document shows it.
  "$hyq" templates check --per-kind 14000 --seed 1 "$collected" --json > "$d/check.json" || say "the check found differences: $d/check.json"
  rm -f "$d/bench.jsonl"
  for _ in 1 2 3; do "$hyq" bench --json >> "$d/bench.jsonl"; done
  # The CNN's dataset labelled by the fast heuristics (both halves).
  # evaluate rebuilds the CNN's dataset from the recipe its weights record when the folder holds another.
  "$hyq" evaluate --json > /dev/null
  for half in train test; do
    "$hyq" templates label "target/cnn/dataset/$half.safetensors" --out "$d/label_$half.safetensors" --json > "$d/label_$half.json"
  done
  rm -f "$d/runs.txt"
  # Both correction modes (and blind) on the gap course with the exact map and the camera's
  # noisy maps, and on terrain the generator does not make; wall time per batch of 10.
  local conditions=("gap_exact|--scene gap --perception exact" "gap_camera1|--scene gap --perception camera --perception-noise 1"
    "gap_camera2|--scene gap --perception camera --perception-noise 2" "tilted_exact|--scene models/hyq/scenes/tilted.xml --perception exact")
  for c in "${conditions[@]}"; do
    local name=${c%%|*} opts=${c#*|}
    for m in 0 1 2; do
      local t0; t0=$(date +%s.%N)
      # shellcheck disable=SC2086
      "$hyq" run $opts --vx 0.5 --duration 15 --seeds 10 --set correction.mode=$m --json --out "$d/${name}_m$m" > "$d/${name}_m$m.json"
      echo "${name}_m$m|$(echo "$(date +%s.%N) - $t0" | bc)|$opts" >> "$d/runs.txt"
    done
  done
}

sections=("$@")
[ ${#sections[@]} -gt 0 ] || sections=(machine demo trot stand templates evaluate bench dostep batch masters camera_figures camera_speed depth_source)
for s in "${sections[@]}"; do
  case "$s" in
    machine|demo|trot|stand|templates|evaluate|bench|dostep|batch|masters|camera|camera_figures|camera_speed|depth_source|swing|flipflop|camera_start|margin|heuristics|studies|studybench|contact)
      # The commit each section's figures come from (sections are rerun one by one).
      echo "$(git rev-parse --short HEAD)$(git diff --quiet HEAD -- . ':!docs' || echo '+changes')" > "$out/$s.commit"
      "$s" ;;
    *) echo "unknown section: $s" >&2; exit 2 ;;
  esac
done
# Rendered beside it first: the renderer reads the committed document for the sections not
# rerun here, and a failed render leaves it as it was.
.venv/bin/python scripts/results.py "$out" docs/RESULTS.md > docs/RESULTS.md.new
mv docs/RESULTS.md.new docs/RESULTS.md
say "wrote docs/RESULTS.md"
