#!/usr/bin/env bash
# Idempotent set-up for a fresh Debian machine (Python 3.11, root or sudo), from the lock:
#   1. the Debian packages below (apt-get install -y), when missing;
#   2. a virtual environment at .venv in the repository root;
#   3. uv at the version uv.lock pins, then `uv sync --frozen`: every distribution in uv.lock for
#      raptor's render, ros, train and dev extras, at the lock's exact version and hash, and
#      nothing else (raptor itself editable).
# A warm re-run does no network work: it returns when the stamp for the current uv.lock,
# pyproject.toml and this script exists. docs/SETUP.md explains the lock and how to refresh it.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

log() { printf '[setup] %s\n' "$*" >&2; }

# The Debian packages raptor needs; README.md lists the same (tests/test_setup.py checks it).
# Mesa EGL and GLib: pyrender's headless renderer (PYOPENGL_PLATFORM=egl) and OpenCV.
APT_PACKAGES=(libegl1 libegl-mesa0 libgl1-mesa-dri libglib2.0-0)
EXTRAS=(render ros train dev)

# 1. Debian packages.
missing=()
for pkg in "${APT_PACKAGES[@]}"; do
    dpkg -s "$pkg" >/dev/null 2>&1 || missing+=("$pkg")
done
if [ "${#missing[@]}" -gt 0 ]; then
    log "installing Debian packages: ${missing[*]}"
    SUDO=""
    [ "$(id -u)" -eq 0 ] || SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi

# 2. Python 3.11 (the lock is resolved for it) and the virtual environment.
PY="${RAPTOR_PYTHON:-python3.11}"
if ! command -v "$PY" >/dev/null 2>&1 ||
    ! "$PY" -c 'import sys; sys.exit(0 if sys.version_info[:2] == (3, 11) else 1)'; then
    log "error: raptor's lock is for CPython 3.11 (python3.11 on PATH, or RAPTOR_PYTHON=...)"
    exit 1
fi
stamp=".venv/.raptor-setup-$(cat uv.lock pyproject.toml scripts/setup.sh | sha256sum | cut -c1-16)"
[ -f "$stamp" ] && exit 0
if [ ! -x .venv/bin/python ]; then
    log "creating .venv with $PY"
    "$PY" -m venv --without-pip .venv
fi

# 3. uv at the lock's version (installed into .venv by the system's pip), then the lock.
uv_version=$(awk '/^name = "uv"$/ { getline; gsub(/[^0-9.]/, ""); print; exit }' uv.lock)
if [ -z "$uv_version" ]; then
    log "error: uv.lock pins no uv (it belongs in the dev extra): run scripts/lock.sh"
    exit 1
fi
if [ "$(.venv/bin/uv --version 2>/dev/null | cut -d' ' -f2)" != "$uv_version" ]; then
    log "installing uv $uv_version"
    "$PY" -m pip --python .venv/bin/python install -q --disable-pip-version-check \
        "uv==$uv_version" 2>&1 | { grep -v '^WARNING: Location' || true; } >&2
fi
# torch is the CPU wheel on this machine's disk: uv.lock pins it by version and path, but uv
# records no hash for a local flat index, so the wheel's hash is checked here.
TORCH_WHEEL_SHA256=6746dbcbeb526eb61330b76b41ff1b4eb848951103a892eeb080dfa2b264667b
torch_wheel=$(awk '/^name = "torch"$/ { t = 1 } t && /path = / { gsub(/.*path = "|".*/, ""); print; exit }' uv.lock)
if [ -n "$torch_wheel" ]; then
    if [ ! -f "$torch_wheel" ]; then
        log "error: uv.lock's torch wheel $torch_wheel is not on this machine (docs/SETUP.md)"
        exit 1
    fi
    if [ "$(sha256sum "$torch_wheel" | cut -d' ' -f1)" != "$TORCH_WHEEL_SHA256" ]; then
        log "error: $torch_wheel is not the wheel uv.lock was made with (sha256 differs)"
        exit 1
    fi
fi
log "installing uv.lock into .venv (extras: ${EXTRAS[*]})"
extra_args=()
for extra in "${EXTRAS[@]}"; do extra_args+=(--extra "$extra"); done
UV_PROJECT_ENVIRONMENT=.venv UV_PYTHON_DOWNLOADS=never \
    .venv/bin/uv sync --frozen --quiet --python .venv/bin/python "${extra_args[@]}"
.venv/bin/python -c 'import raptor, cv2, numpy, scipy' >/dev/null
rm -f .venv/.raptor-setup-*
touch "$stamp"
