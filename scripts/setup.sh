#!/usr/bin/env bash
# apeloop set-up: system packages where this machine needs them, then the virtual environment
# at .venv with apeloop and its dependencies. Safe to run again: every step checks first.
set -euo pipefail
cd "$(dirname "$0")/.."
log() { printf '[setup] %s\n' "$*" >&2; }

as_root() { if [ "$(id -u)" = 0 ]; then "$@"; elif command -v sudo >/dev/null; then sudo "$@"; else log "need root for: $*"; return 1; fi; }

version_ge() { [ "$(printf '%s\n%s\n' "$2" "$1" | sort -V | head -n1)" = "$2" ]; }

# --- Vulkan: SAPIEN renders through Vulkan. A GPU driver, or Mesa's lavapipe >= 24.3 on CPU.
vulkan_ok() {
  ls /usr/share/vulkan/icd.d/nvidia_icd.json /etc/vulkan/icd.d/nvidia_icd.json >/dev/null 2>&1 && return 0
  if command -v dpkg-query >/dev/null; then
    local v
    v=$(dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null | sed 's/^[0-9]*://; s/[-~+].*//') || v=""
    [ -n "$v" ] && version_ge "$v" 24.3 && return 0
  fi
  return 1
}

if vulkan_ok; then
  log "Vulkan driver present"
elif [ -r /etc/debian_version ] && command -v apt-get >/dev/null; then
  . /etc/os-release
  apt_opts=()
  if [ "${VERSION_CODENAME:-}" = "bookworm" ]; then
    src=/etc/apt/sources.list.d/apeloop-backports.sources
    if [ ! -f "$src" ]; then
      log "adding bookworm-backports for Mesa >= 24.3"
      printf 'Types: deb\nURIs: http://deb.debian.org/debian\nSuites: bookworm-backports\nComponents: main\nSigned-By: /usr/share/keyrings/debian-archive-keyring.gpg\n' | as_root tee "$src" >/dev/null
    fi
    apt_opts=(-t bookworm-backports)
  fi
  log "installing Mesa's lavapipe Vulkan driver"
  as_root apt-get update -qq
  DEBIAN_FRONTEND=noninteractive as_root apt-get install -y -qq "${apt_opts[@]}" mesa-vulkan-drivers libvulkan1 >/dev/null
  vulkan_ok || { log "Mesa Vulkan driver still older than 24.3; SAPIEN cannot render on CPU"; exit 1; }
else
  log "no Vulkan driver and no apt-get: install a Vulkan driver (Mesa >= 24.3 lavapipe) by hand"; exit 1
fi

# --- Python environment: exactly requirements.lock (every package, its version and its hashes),
# then apeloop itself, editable, with no dependency resolution of its own.
PY=${PYTHON:-python3}
if ! "$PY" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
  log "requirements.lock is resolved for CPython 3.11 (Debian 12's); $("$PY" --version 2>&1) found: set PYTHON=python3.11"
  exit 1
fi
if [ ! -x .venv/bin/python ]; then
  log "creating .venv"
  "$PY" -m venv .venv
fi
VPY=.venv/bin/python
stamp=.venv/.apeloop-installed
want=$(cat requirements.lock pyproject.toml | sha256sum | cut -d' ' -f1)
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && "$VPY" scripts/lockcheck.py >/dev/null 2>&1 \
  && "$VPY" -c "import harness, tasks, dicart, policies, baselines" 2>/dev/null; then
  log "Python environment up to date (requirements.lock)"
else
  log "installing requirements.lock into .venv"
  # --no-deps: the lock already holds every dependency; --require-hashes: every file is the locked one.
  # The CPU build of torch (torch==...+cpu) is found where pip finds links (PIP_FIND_LINKS or pip.conf;
  # elsewhere: PIP_EXTRA_INDEX_URL=https://download.pytorch.org/whl/cpu).
  "$VPY" -m pip install -q --require-hashes --no-deps -r requirements.lock
  # Installed packages the lock does not hold (left from an earlier lock) are removed.
  extra=$("$VPY" scripts/lockcheck.py 2>/dev/null | sed -n 's/^\([^ ]*\) .* installed, not in the lock$/\1/p' || true)
  if [ -n "$extra" ]; then
    log "removing packages the lock does not hold: $(echo $extra)"
    "$VPY" -m pip uninstall -q -y $extra
  fi
  "$VPY" -m pip install -q --no-deps --no-build-isolation -e .
  if ! "$VPY" scripts/lockcheck.py >&2; then
    log ".venv does not equal requirements.lock after installing it"; exit 1
  fi
  echo "$want" > "$stamp"
fi
log "ready: .venv/bin/apeloop"
