#!/usr/bin/env bash
# Idempotent set-up for a fresh machine with a Rust toolchain and python3:
# Debian packages, the Python venv, the MuJoCo library link, the release build and
# the packaged FMU. Every other script calls this first; re-running it is cheap.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

log() { printf '\033[1m[setup %s]\033[0m %s\n' "$(date +%T)" "$*" >&2; }

# Debian packages: fontconfig/freetype for the plots' text, DejaVu fonts; Mesa's EGL for
# MuJoCo's offscreen renderer (the videos), no display needed.
apt_packages=(libfontconfig1-dev libfreetype-dev fonts-dejavu-core pkg-config libegl1 libegl-mesa0 libgl1-mesa-dri)
missing=()
for p in "${apt_packages[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  log "installing Debian packages: ${missing[*]}"
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi

# Python venv with pinned fmpy and mujoco.
stamp=".venv/.requirements-$(sha256sum python/requirements.txt python/pyproject.toml | sha256sum | cut -c1-16)"
if [ ! -f "$stamp" ]; then
  log "creating the Python environment in .venv"
  [ -x .venv/bin/python ] || python3 -m venv .venv
  .venv/bin/pip install -q --upgrade pip >/dev/null
  .venv/bin/pip install -q -r python/requirements.txt
  .venv/bin/pip install -q -e python >/dev/null
  rm -f .venv/.requirements-*
  touch "$stamp"
fi

# libmujoco from the wheel, linked where mujoco-rs and the harness look for it.
lib=$(.venv/bin/python -c 'import mujoco, pathlib; print(next(pathlib.Path(mujoco.__file__).parent.glob("libmujoco.so.*")))')
mkdir -p .mujoco
ln -sf "$lib" .mujoco/libmujoco.so
ln -sf "$lib" ".mujoco/$(basename "$lib")"

if [ "${SETUP_SKIP_BUILD:-0}" != 1 ]; then
  log "building (release)"
  cargo build --release --workspace --quiet
  log "packaging the FMUs and the trial SSP"
  ./target/release/hyq package --quiet
  log "packaging the trial as one container FMU"
  .venv/bin/python -m hyq_vfa.trial_fmu >/dev/null
  log "ready"
fi
