#!/usr/bin/env bash
# Install the system programs the tests run, for CI (.ci/run) and for a developer's machine:
#
# * Debian's openfoam (v1912 on Debian 12) and openfoam-examples: the end-to-end tests run the solver
#   (tests/validation/test_e2e_openfoam.py, marker `openfoam`) and OpenFOAM's own tutorials (the hopper tutorial on 4
#   ranks with mpirun: tests/validation/test_e2e_openfoam_hopper.py; openmpi-bin comes with openfoam, via mpi-default-bin);
# * Debian's lammps, lammps-examples, liggghts and liggghts-doc: LAMMPS's and LIGGGHTS's own examples;
# * node's mathjax-full@3 (from the npm registry, into .ci-node/) for the docs' formula check.
#
# Idempotent (what is installed is left alone); quiet and non-interactive. It FAILS (exit 1, one line
# saying what could not be installed) when an install is impossible: in CI a test that would skip for
# want of these programs counts as a failure, so CI stops here with the reason instead.
#
# Measured on Debian 12 (2 cores): apt-get update ~1 s; openfoam ~14 s (~67 MB download, ~450 MB on
# disk); the programs run without sourcing etc/bashrc (broken in this package):
#   export WM_PROJECT_DIR=/usr/share/openfoam
set -u
cd "$(dirname "$0")/.."

say() { echo "install_system: $*"; }
fail() { say "$*"; exit 1; }

PACKAGES="openfoam openfoam-examples lammps lammps-examples liggghts liggghts-doc"
need=""
for pkg in $PACKAGES; do
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || need="$need $pkg"
done

if [ -n "$need" ]; then
    command -v apt-get >/dev/null 2>&1 || fail "no apt-get on this system; cannot install:$need"
    SUDO=""
    if [ "$(id -u)" != "0" ]; then
        if command -v sudo >/dev/null 2>&1 && sudo -n true >/dev/null 2>&1; then
            SUDO="sudo -n"
        else
            fail "not root and no password-less sudo; cannot install:$need"
        fi
    fi
    TO=""
    command -v timeout >/dev/null 2>&1 && TO="timeout 900"
    APT_OPTS="-o DPkg::Lock::Timeout=120 -o Dpkg::Use-Pty=0"
    start=$(date +%s)
    log=$(mktemp "${TMPDIR:-/tmp}/install_system.XXXXXX.log")
    # shellcheck disable=SC2086  # word splitting of $SUDO, $TO, $APT_OPTS and $need is intended
    $TO $SUDO env DEBIAN_FRONTEND=noninteractive apt-get $APT_OPTS update -qq >"$log" 2>&1 \
        || fail "apt-get update failed (last line: $(tail -n 1 "$log"); log: $log)"
    # shellcheck disable=SC2086
    $TO $SUDO env DEBIAN_FRONTEND=noninteractive apt-get $APT_OPTS install -y -qq --no-install-recommends \
        $need >>"$log" 2>&1 \
        || fail "apt-get install$need failed (last line: $(tail -n 1 "$log"); log: $log)"
    rm -f "$log"
    say "installed$need in $(( $(date +%s) - start )) s"
else
    say "Debian packages already installed ($PACKAGES)"
fi

missing=""
for exe in blockMesh icoUncoupledKinematicParcelFoam foamListTimes postProcess decomposePar reconstructPar \
           lmp liggghts node npm; do
    command -v "$exe" >/dev/null 2>&1 || missing="$missing $exe"
done
[ -z "$missing" ] || fail "installed, but not on PATH:$missing"

if ! NODE_PATH="$PWD/.ci-node/node_modules" node -e "require.resolve('mathjax-full/js/mathjax.js')" \
        >/dev/null 2>&1; then
    mkdir -p .ci-node
    npm install --prefix .ci-node --no-audit --no-fund --silent mathjax-full@3 >/dev/null 2>&1 \
        || fail "npm install mathjax-full@3 failed"
    say "installed mathjax-full@3 into .ci-node/"
fi
exit 0
