#!/usr/bin/env bash
# Silo example: re-run the OpenFOAM v1912 DEM case in this folder, then coarse-grain it with demcg.
#
#   ./run.sh                   END_TIME=2 s (~2 min CPU on one core; the packing is at rest from t ~ 1.5 s)
#   END_TIME=1 ./run.sh        a quick look (still settling)
#   DATA=/path/to/case ./run.sh    skip OpenFOAM, coarse-grain an existing run (e.g. ../shared/data/openfoam/silo)
#
# Variables (all optional):
#   END_TIME        [s] simulated end time (default 2)
#   WRITE_INTERVAL  [s] output interval (default 0.1)
#   RUN_DIR         where the case is copied and run (default ./run; this folder's dictionaries stay untouched)
#   OUT_DIR         demcg outputs (default ./out)
#   TIMES           demcg time selection (default "0.8*END_TIME:END_TIME", i.e. 1.6:2, at rest)
#   RERUN=1         re-run OpenFOAM even if RUN_DIR already holds END_TIME
#   DATA            an existing case to coarse-grain instead of running OpenFOAM
# OpenFOAM: Debian's `openfoam` package (ci/install_openfoam.sh). Its etc/bashrc is not needed (and broken);
# WM_PROJECT_DIR=/usr/share/openfoam is enough.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
name=silo
END_TIME=${END_TIME:-2}
WRITE_INTERVAL=${WRITE_INTERVAL:-0.1}
RUN_DIR=${RUN_DIR:-$here/run}
OUT_DIR=${OUT_DIR:-$here/out}
TIMES=${TIMES:-$(awk -v e="$END_TIME" 'BEGIN { printf "%g:%g", 0.8 * e, e }')}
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
    echo "error: $solver / blockMesh not on PATH: install Debian's openfoam (ci/install_openfoam.sh)," >&2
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

# -------------------------------------------------------------------------------------------- demcg
mkdir -p "$OUT_DIR"
if ! command -v demcg >/dev/null 2>&1; then
    echo "error: demcg not on PATH (pip install -e . in the repository root)" >&2
    exit 1
fi
set -x
demcg info "$CASE" --time "$TIMES" --check-forces
# time-averaged fields on the case's own OpenFOAM mesh (8 x 35 cells, cell binning), VTK for ParaView
demcg fields "$CASE" --times "$TIMES" --time-average --openfoam-mesh --kernel heaviside -o "$OUT_DIR/fields_foam"
# and on a finer uniform (x, y) grid averaged over the thickness z (the paper's Fig. 4a)
demcg fields "$CASE" --times "$TIMES" --time-average --grid 30x140x1 --average z --kernel gaussian --width 0.5d \
    -o "$OUT_DIR/fields_xy"
# height profile averaged across the width, as CSV: y, rho, phi, sigma_yy, p, ..., *_se
demcg profile "$CASE" --times "$TIMES" --axis y --bins 70 --kernel gaussian --width 0.5d \
    -o "$OUT_DIR/profile_y.csv"
# hydrostatic (upper part) and Janssen fits of p against depth (the paper's Fig. 4b), silo width 0.075 m;
# also writes out/profile_y_janssen.png
demcg fit janssen "$OUT_DIR/profile_y.csv" --width 0.075 --json > "$OUT_DIR/janssen.json"
set +x
echo "== outputs in $OUT_DIR"
