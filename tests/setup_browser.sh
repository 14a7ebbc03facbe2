#!/usr/bin/env bash
# Install a headless browser for tests/pipeline/report/test_report_browser.py (Debian's chromium).
# Safe to run repeatedly: does nothing when a chromium binary is already on PATH.
# Called from the Makefile / .ci/run before the tests; needs root (apt-get) on Debian.
set -euo pipefail

if command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1; then
    echo "setup_browser: $(command -v chromium || command -v chromium-browser) already installed"
    exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
    echo "setup_browser: no apt-get on this machine; install chromium by hand" >&2
    exit 1
fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null 2>&1; then SUDO="sudo"; else
        echo "setup_browser: not root and no sudo; cannot install chromium" >&2
        exit 1
    fi
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends chromium fonts-dejavu-core >/dev/null
echo "setup_browser: installed $(command -v chromium) ($(chromium --version 2>/dev/null || true))"
