#!/usr/bin/env bash
# adcpkit quick start: ./adcpkit.sh demo | ./adcpkit.sh test
# Sets up a virtual environment in .venv (Python >= 3.11, pip from PyPI), installs adcpkit with
# its notebook, test and dask extras, then runs the main job (demo) or the whole test suite (test,
# over all the machine's cores with pytest-xdist).
# For `test`, when run as root on Debian/Ubuntu it also installs (once) the system packages of the
# browser and LaTeX tests: chromium (tests/test_browser.py drives it with Playwright) and the
# smallest TeX Live with booktabs (pdflatex compiles the LaTeX tables). Without them those tests
# skip with a one-line reason; ADCPKIT_REQUIRE_SYSTEM=1 (set by .ci/run) makes a failed install fatal.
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

# Debian packages of the browser and LaTeX tests: checked first, apt-get only for what is missing.
system_packages() {
    local missing=()
    [ -x "${ADCPKIT_CHROMIUM:-/usr/bin/chromium}" ] || command -v chromium >/dev/null 2>&1 || missing+=(chromium fonts-liberation)
    if ! command -v pdflatex >/dev/null 2>&1 || ! kpsewhich booktabs.sty >/dev/null 2>&1; then
        missing+=(texlive-latex-base texlive-latex-recommended)
    fi
    [ "${#missing[@]}" -eq 0 ] && return 0
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        echo "adcpkit.sh: installing ${missing[*]} with apt-get (browser and LaTeX tests)" >&2
        if apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
            apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null; then
            return 0
        fi
        echo "adcpkit.sh: apt-get install ${missing[*]} failed" >&2
    else
        echo "adcpkit.sh: ${missing[*]} missing (not root or no apt-get): those tests will skip" >&2
    fi
    if [ "${ADCPKIT_REQUIRE_SYSTEM:-0}" = 1 ]; then
        echo "adcpkit.sh: ADCPKIT_REQUIRE_SYSTEM=1 and ${missing[*]} could not be installed" >&2
        exit 1
    fi
}

case "${1:-}" in
    demo)
        setup
        shift
        exec "$VENV/bin/python" -m adcpkit demo "$@"
        ;;
    test)
        setup
        system_packages
        shift
        # over the machine's cores (pytest-xdist; ADCPKIT_TEST_WORKERS=0 runs in one process);
        # a file's tests stay on one worker, so its module fixtures are built once
        exec "$VENV/bin/python" -m pytest -n "${ADCPKIT_TEST_WORKERS:-auto}" --dist loadfile "$@"
        ;;
    *)
        echo "usage: $0 demo|test [extra arguments]" >&2
        exit 2
        ;;
esac
