#!/usr/bin/env bash
# uv.lock: check it, refresh it, or try the newest versions against the suite (docs/SETUP.md).
#   scripts/lock.sh              re-resolve uv.lock against today's index: every package to the
#                                newest version pyproject.toml allows (uv lock --upgrade)
#   scripts/lock.sh --check      exit 1 when uv.lock no longer matches pyproject.toml
#                                (a dependency or range added, removed or changed)
#   scripts/lock.sh --try-newest run the whole suite (scripts/test.sh) in a scratch copy of the
#                                working tree against a freshly resolved lock; uv.lock here is
#                                left as it is, and the versions that would move are printed
# uv comes from .venv (the version uv.lock pins; scripts/setup.sh installs it), or from $UV.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

log() { printf '[lock] %s\n' "$*" >&2; }

mode="${1:-refresh}"
case "$mode" in
    refresh | --check | --try-newest) ;;
    -h | --help)
        sed -n '2,10p' "${BASH_SOURCE[0]}" | cut -c3-
        exit 0
        ;;
    *)
        log "error: unknown option '$mode' (expected --check, --try-newest or nothing)"
        exit 2
        ;;
esac

UV="${UV:-.venv/bin/uv}"
if [ ! -x "$UV" ]; then
    bash scripts/setup.sh
fi
UV="$(cd "$(dirname "$UV")" && pwd)/$(basename "$UV")"
export UV_PYTHON_DOWNLOADS=never LC_ALL=C

# "name version" lines of a uv.lock, for the report of what moved.
versions() { awk '/^name = / { n = $3 } /^version = / && n { print n, $3; n = "" }' "$1" | tr -d '"'; }

case "$mode" in
    --check)
        if "$UV" lock --check --python 3.11 --quiet; then
            log "uv.lock matches pyproject.toml"
        else
            log "uv.lock does not match pyproject.toml: run scripts/lock.sh and commit uv.lock"
            exit 1
        fi
        ;;
    refresh)
        old=$(mktemp)
        cp uv.lock "$old"
        "$UV" lock --upgrade --python 3.11
        log "versions that moved (old -> new):"
        join -a1 -a2 -e '-' -o 0,1.2,2.2 <(versions "$old" | sort) <(versions uv.lock | sort) |
            awk '$2 != $3 { printf "  %s %s -> %s\n", $1, $2, $3 }' >&2
        rm -f "$old"
        log "now run scripts/test.sh, then commit uv.lock"
        ;;
    --try-newest)
        scratch=$(mktemp -d)
        log "scratch copy: $scratch"
        git ls-files -z --cached --others --exclude-standard |
            tar --null -T - -cf - | tar -xf - -C "$scratch"
        (cd "$scratch" && UV="$UV" bash scripts/lock.sh)
        if (cd "$scratch" && bash scripts/test.sh); then
            log "the suite passes with the newest versions: scripts/lock.sh refreshes uv.lock"
        else
            log "the suite fails with the newest versions (scratch copy kept: $scratch)"
            exit 1
        fi
        rm -rf "$scratch"
        ;;
esac
