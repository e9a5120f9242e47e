#!/usr/bin/env bash
# adcpkit quick start: ./adcpkit.sh demo | ./adcpkit.sh test
# Sets up a virtual environment in .venv (Python >= 3.11, pip from PyPI), installs adcpkit with
# its notebook, test and dask extras, then runs the main job (demo) or the whole test suite (test).
set -euo pipefail
cd "$(dirname "$0")"
PY="${PYTHON:-python3}"
VENV="${ADCPKIT_VENV:-.venv}"

setup() {
    if ! "$PY" -c 'import sys; sys.exit(sys.version_info < (3, 11))' 2>/dev/null; then
        echo "adcpkit needs Python >= 3.11; '$PY' is $("$PY" --version 2>&1). Set PYTHON=/path/to/python3.11" >&2
        exit 1
    fi
    local stamp="$VENV/.adcpkit-installed"
    if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
        "$PY" -m venv "$VENV"
        "$VENV/bin/python" -m pip install --quiet --upgrade pip
        "$VENV/bin/python" -m pip install --quiet -e ".[notebook,test,dask,docs]"
        touch "$stamp"
    fi
    export MPLBACKEND=Agg
}

case "${1:-}" in
    demo)
        setup
        shift
        exec "$VENV/bin/python" -m adcpkit demo "$@"
        ;;
    test)
        setup
        shift
        exec "$VENV/bin/python" -m pytest "$@"
        ;;
    *)
        echo "usage: $0 demo|test [extra arguments]" >&2
        exit 2
        ;;
esac
