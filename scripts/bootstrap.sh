#!/usr/bin/env bash
# One-time set-up used by `make demo`, `make test`, `make lint` and `make bench`: Debian's
# libusb-1.0-0 (Open3D's wheel links against it and fails at import without it), the virtual
# environment, the exact versions CI tested (requirements.lock, written by `make lock`), and an
# editable install of roverslam on top without touching them, then the numba kernels compiled
# into their caches once (scripts/warm_kernels.py), so that the tests' processes and the first
# demo load them instead of each compiling them. Re-running it is cheap: it re-installs only
# when requirements.lock or pyproject.toml changed since the last install, and re-compiles only
# when that or a kernel file (its size or modification time, numba's own key) changed.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
LOCK=requirements.lock

# the cache read whole first: `ldconfig -p | grep -q` under pipefail fails at random, when grep
# exits at its match before ldconfig has written the rest (SIGPIPE), and re-installs
libs=$(ldconfig -p 2>/dev/null || true)
if ! grep -q 'libusb-1.0.so.0' <<<"$libs"; then
    echo "bootstrap: installing Debian's libusb-1.0-0 (needed by Open3D)" >&2
    SUDO=""
    if [ "$(id -u)" != 0 ]; then SUDO="sudo"; fi
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq libusb-1.0-0 >/dev/null
fi

stamp=.venv/.roverslam-installed
if [ ! -x .venv/bin/python ]; then
    echo "bootstrap: creating .venv" >&2
    "$PYTHON" -m venv .venv
fi
want=$(cat "$LOCK" pyproject.toml | sha256sum | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    echo "bootstrap: installing $LOCK, then roverslam (editable, no dependencies)" >&2
    .venv/bin/python -m pip install -q --upgrade pip
    .venv/bin/python -m pip install -q -r "$LOCK"
    .venv/bin/python -m pip install -q --no-deps -e .
    echo "$want" > "$stamp"
fi

# numba keys each cached kernel by its source file's path, size and modification time: a fresh
# clone, or an edited kernel file, has none cached
kstamp=.venv/.roverslam-kernels
kernels=$(grep -l 'cache=True' sim/*.py perception/*.py | sort)
kwant=$( (echo "$want"; stat -c '%n %s %Y' $kernels) | sha256sum | cut -d' ' -f1)
if [ ! -f "$kstamp" ] || [ "$(cat "$kstamp")" != "$kwant" ]; then
    echo "bootstrap: compiling the numba kernels into their caches (scripts/warm_kernels.py)" >&2
    if .venv/bin/python scripts/warm_kernels.py; then
        echo "$kwant" > "$kstamp"
    else
        echo "bootstrap: warming the kernels failed; each process compiles them instead" >&2
    fi
fi
