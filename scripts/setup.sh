#!/usr/bin/env bash
# Create .venv with Python >= 3.12 and install lambdamuscle (editable) with its test tools.
# LAMBDAMUSCLE_EXTRAS adds optional extras, e.g. LAMBDAMUSCLE_EXTRAS=pardiso for MKL PARDISO
# (about 1 GB of MKL libraries; CI installs it so that its tests run).
set -euo pipefail
cd "$(dirname "$0")/.."
ok_python() {  # runs, and is Python >= 3.12
    "$1" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 12) else 1)' >/dev/null 2>&1
}
find_python() {
    for cand in python3.12 python3.13 python3; do
        p=$(command -v "$cand" 2>/dev/null) && ok_python "$p" && { echo "$p"; return 0; }
    done
    if command -v pyenv >/dev/null 2>&1; then
        for v in $(pyenv versions --bare 2>/dev/null | grep -E '^3\.1[2-9]' | sort -V); do
            p=$(PYENV_VERSION="$v" pyenv which python3 2>/dev/null) && ok_python "$p" \
                && { echo "$p"; return 0; }
        done
    fi
    return 1
}
PY=$(find_python) || { echo "setup: need Python >= 3.12 (python3.12 on PATH or through pyenv)" >&2; exit 1; }
echo "setup: using $PY ($("$PY" --version))"
if [ ! -x .venv/bin/python ]; then "$PY" -m venv .venv; fi
.venv/bin/python -m pip install --quiet --upgrade pip
extras="test${LAMBDAMUSCLE_EXTRAS:+,$LAMBDAMUSCLE_EXTRAS}"
case "$extras" in *[!a-z0-9,_-]*) echo "setup: LAMBDAMUSCLE_EXTRAS='$LAMBDAMUSCLE_EXTRAS': only extra names separated by commas (e.g. pardiso)" >&2; exit 1;; esac
echo "setup: installing lambdamuscle[$extras]"
.venv/bin/python -m pip install --quiet -e ".[$extras]"
echo "setup: done (.venv)"
