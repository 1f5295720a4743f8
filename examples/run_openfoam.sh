#!/usr/bin/env bash
# Shared by examples/*/run.sh (sourced, not run): set up CASE, either an existing run (DATA) or a fresh
# OpenFOAM run of the dictionaries beside the calling script. Expects: here, name, END_TIME, WRITE_INTERVAL,
# RUN_DIR (all set by the caller).
export WM_PROJECT_DIR=${WM_PROJECT_DIR:-/usr/share/openfoam}
solver=icoUncoupledKinematicParcelFoam

latest_time() {  # latest output time directory of case $1 that holds a cloud ("" if none)
    ls -1 "$1" 2>/dev/null | awk '/^[0-9.eE+-]+$/' | sort -g | while read -r t; do
        [ -d "$1/$t/lagrangian/kinematicCloud" ] && echo "$t"; done | tail -n 1
}

# ------------------------------------------------------------------------------------------ OpenFOAM
if [ -n "${DATA:-}" ]; then
    CASE=$DATA
    echo "== using the existing run $CASE (OpenFOAM not run)"
elif [ "${RERUN:-0}" != 1 ] && [ -n "$(latest_time "$RUN_DIR")" ] \
        && awk -v a="$(latest_time "$RUN_DIR")" -v b="$END_TIME" 'BEGIN { exit !(a + 0 >= b - 1e-9) }'; then
    CASE=$RUN_DIR
    echo "== $RUN_DIR already holds t = $(latest_time "$RUN_DIR") (RERUN=1 to run OpenFOAM again)"
elif ! command -v "$solver" >/dev/null 2>&1 || ! command -v blockMesh >/dev/null 2>&1; then
    echo "error: $solver / blockMesh not on PATH: install Debian's openfoam (ci/install_system.sh)," >&2
    echo "       or coarse-grain an existing run: DATA=/path/to/$name ./run.sh" >&2
    exit 1
else
    CASE=$RUN_DIR
    rm -rf "$RUN_DIR"
    mkdir -p "$RUN_DIR"
    cp -r "$here/system" "$here/constant" "$here/0" "$RUN_DIR/"
    sed -i -e "s/^endTime .*/endTime         $END_TIME;/" \
           -e "s/^writeInterval .*/writeInterval   $WRITE_INTERVAL;/" "$RUN_DIR/system/controlDict"
    echo "== blockMesh"
    (cd "$RUN_DIR" && blockMesh > log.blockMesh 2>&1)
    echo "== $solver to t = $END_TIME s (log: $RUN_DIR/log.$solver)"
    start=$(date +%s)
    # keep the log in the case: demcg's force recovery reads the collision sub-cycle count from it
    (cd "$RUN_DIR" && "$solver" > "log.$solver" 2>&1)
    echo "== OpenFOAM done in $(( $(date +%s) - start )) s wall, latest time $(latest_time "$RUN_DIR")"
    if [ -z "$(latest_time "$RUN_DIR")" ]; then
        echo "error: no output time written (WRITE_INTERVAL=$WRITE_INTERVAL > END_TIME=$END_TIME?)" >&2
        exit 1
    fi
fi

