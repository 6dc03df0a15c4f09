#!/usr/bin/env bash
# Sets up BiGrasp Cell on a fresh Debian machine: system libraries, a virtual
# environment in .venv, and the package with its test dependencies.
set -euo pipefail
cd "$(dirname "$0")"

if command -v apt-get >/dev/null 2>&1; then
    SUDO=""
    [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    # open3d needs libusb; MuJoCo's EGL/OSMesa renderers need the GL libraries.
    $SUDO apt-get update -qq
    $SUDO apt-get install -y -qq libusb-1.0-0 libgl1 libegl1 libgomp1 >/dev/null
    # Headless Chromium: the preview page's test opens it as a browser would.
    $SUDO apt-get install -y -qq chromium >/dev/null
fi

PYTHON="${PYTHON:-python3}"
[ -d .venv ] || "$PYTHON" -m venv .venv
.venv/bin/pip install -q --upgrade pip
# The CPU build of torch first: an unpinned torch would pull a multi-GB CUDA build.
.venv/bin/pip install -q torch==2.13.0
# ray: the optional extra of `--ray`, installed so that its tests run too.
.venv/bin/pip install -q -e '.[dev,ray]'
echo "BiGrasp Cell is set up in .venv"
