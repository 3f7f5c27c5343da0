#!/bin/sh
# The browser of the studio's tests (tests/test_studio_browser.py): Debian's chromium and its
# chromedriver, installed when missing. Needs root (apt-get); `make test` runs this first.
set -e
if [ -x /usr/bin/chromium ] && [ -x /usr/bin/chromedriver ]; then
    exit 0
fi
SUDO=""
if [ "$(id -u)" != "0" ]; then
    if command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
        SUDO="sudo -n"
    else
        echo "tests/install_browser.sh: chromium and chromium-driver are missing; install them as root:" >&2
        echo "    apt-get install -y chromium chromium-driver" >&2
        exit 1
    fi
fi
$SUDO env DEBIAN_FRONTEND=noninteractive apt-get update -q
$SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends chromium chromium-driver
