#!/usr/bin/env bash
# Install Debian's `openfoam` package (v1912 on Debian 12) for the end-to-end test
# tests/test_e2e_openfoam.py (pytest marker `openfoam`).
#
# * idempotent: does nothing if icoUncoupledKinematicParcelFoam is already on PATH;
# * quiet and non-interactive (DEBIAN_FRONTEND=noninteractive, apt-get -qq);
# * never fails: if the install is impossible (no apt-get, not root and no password-less sudo,
#   no network, package missing) it prints one line and exits 0, and the e2e test then skips
#   with the reason "icoUncoupledKinematicParcelFoam not on PATH".
#
# Measured on Debian 12 (2 cores): apt-get update ~1 s, install ~14 s, 26 packages,
# ~67 MB download, ~450 MB on disk (openfoam + libopenfoam + openmpi and friends).
# The applications run without sourcing etc/bashrc (which is broken in this package):
#   export WM_PROJECT_DIR=/usr/share/openfoam
set -u

say() { echo "install_openfoam: $*"; }

if command -v icoUncoupledKinematicParcelFoam >/dev/null 2>&1; then
    say "already installed ($(dpkg-query -W -f='${Version}' openfoam 2>/dev/null || echo 'version unknown')), skipping"
    exit 0
fi

if ! command -v apt-get >/dev/null 2>&1; then
    say "no apt-get on this system; OpenFOAM not installed, the openfoam e2e test will skip"
    exit 0
fi

SUDO=""
if [ "$(id -u)" != "0" ]; then
    if command -v sudo >/dev/null 2>&1 && sudo -n true >/dev/null 2>&1; then
        SUDO="sudo -n"
    else
        say "not root and no password-less sudo; OpenFOAM not installed, the openfoam e2e test will skip"
        exit 0
    fi
fi

export DEBIAN_FRONTEND=noninteractive
# bound the time spent on a hanging network (coreutils timeout; absent -> no bound)
TO=""
command -v timeout >/dev/null 2>&1 && TO="timeout 900"
APT_OPTS="-o DPkg::Lock::Timeout=120 -o Dpkg::Use-Pty=0"
start=$(date +%s)
log=$(mktemp "${TMPDIR:-/tmp}/install_openfoam.XXXXXX.log")
# shellcheck disable=SC2086  # word splitting of $SUDO, $TO and $APT_OPTS is intended
if ! $TO $SUDO env DEBIAN_FRONTEND=noninteractive apt-get $APT_OPTS update -qq >"$log" 2>&1; then
    say "apt-get update failed (last line: $(tail -n 1 "$log"); log: $log); OpenFOAM not installed, the openfoam e2e test will skip"
    exit 0
fi
# shellcheck disable=SC2086
if ! $TO $SUDO env DEBIAN_FRONTEND=noninteractive apt-get $APT_OPTS install -y -qq --no-install-recommends \
        openfoam >>"$log" 2>&1; then
    say "apt-get install openfoam failed (last line: $(tail -n 1 "$log"); log: $log); the openfoam e2e test will skip"
    exit 0
fi

missing=""
for exe in blockMesh icoUncoupledKinematicParcelFoam foamListTimes postProcess; do
    command -v "$exe" >/dev/null 2>&1 || missing="$missing $exe"
done
if [ -n "$missing" ]; then
    say "openfoam installed but missing:$missing (log: $log); the openfoam e2e test may skip"
    exit 0
fi
rm -f "$log"
say "installed openfoam $(dpkg-query -W -f='${Version}' openfoam 2>/dev/null) in $(( $(date +%s) - start )) s"
exit 0
