#!/usr/bin/env bash
# One-time set-up used by `make demo`, `make test` and `make bench`: Debian's libusb-1.0-0
# (Open3D's wheel links against it and fails at import without it), the virtual environment,
# and an editable install of roverslam with its dev extras. Re-running it is cheap: it skips
# what is already done.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}

if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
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
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
    echo "bootstrap: installing roverslam (editable, dev extras)" >&2
    .venv/bin/python -m pip install -q --upgrade pip
    .venv/bin/python -m pip install -q -e '.[dev]'
    touch "$stamp"
fi
