#!/usr/bin/env bash
# Idempotent set-up for a fresh Debian machine (Python >= 3.11, root or sudo):
#   1. the Debian packages headless rendering needs (Mesa EGL), when missing;
#   2. a virtual environment at .venv in the repository root;
#   3. raptor installed editable with the extras the demo and the tests use.
# Re-running it is fast: it does nothing when the stamp for the current pyproject.toml exists.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

log() { printf '[setup] %s\n' "$*" >&2; }

# 1. Debian packages (EGL for pyrender's headless renderer).
apt_pkgs=(libegl1 libegl-mesa0 libgl1-mesa-dri libglib2.0-0)
missing=()
for pkg in "${apt_pkgs[@]}"; do
    dpkg -s "$pkg" >/dev/null 2>&1 || missing+=("$pkg")
done
if [ "${#missing[@]}" -gt 0 ]; then
    log "installing Debian packages: ${missing[*]}"
    SUDO=""
    [ "$(id -u)" -eq 0 ] || SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi

# 2. Python and the virtual environment.
PY=""
for cand in python3.11 python3.12 python3.13 python3; do
    if command -v "$cand" >/dev/null 2>&1 &&
        "$cand" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)'; then
        PY="$cand"
        break
    fi
done
if [ -z "$PY" ]; then
    log "error: raptor needs Python >= 3.11"
    exit 1
fi
if [ ! -x .venv/bin/python ]; then
    log "creating .venv with $PY"
    "$PY" -m venv .venv
fi

# 3. Packages, keyed on the content of pyproject.toml.
EXTRAS="render,ros,train,dev"
stamp=".venv/.raptor-setup-$(cat pyproject.toml scripts/setup.sh | sha256sum | cut -c1-16)"
if [ ! -f "$stamp" ]; then
    log "installing raptor[$EXTRAS] into .venv (first run takes a minute)"
    .venv/bin/python -m pip install -q --disable-pip-version-check --upgrade pip 2>&1 | grep -v '^WARNING: Location' || true
    .venv/bin/python -m pip install -q --disable-pip-version-check -e ".[$EXTRAS]" 2>&1 |
        grep -v '^WARNING: Location' || true
    .venv/bin/python -c 'import raptor, cv2, numpy, scipy' >/dev/null
    rm -f .venv/.raptor-setup-*
    touch "$stamp"
fi
