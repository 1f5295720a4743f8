#!/usr/bin/env bash
# Chute example: re-run the OpenFOAM v1912 DEM case in this folder, then coarse-grain it with demcg.
#
#   ./run.sh                   END_TIME=5 s (~10 min CPU on one core; the flow is steady from t ~ 2.4 s)
#   END_TIME=1 ./run.sh        a quick look (not steady yet)
#   DATA=/path/to/case ./run.sh    skip OpenFOAM, coarse-grain an existing run (e.g. ../shared/data/openfoam/chute)
#
# Variables (all optional):
#   END_TIME        [s] simulated end time (default 5)
#   WRITE_INTERVAL  [s] output interval (default 0.25)
#   RUN_DIR         where the case is copied and run (default ./run; this folder's dictionaries stay untouched)
#   OUT_DIR         demcg outputs (default ./out)
#   TIMES           demcg time selection (default "0.65*END_TIME:END_TIME", i.e. 3.25:5, the steady part)
#   RERUN=1         re-run OpenFOAM even if RUN_DIR already holds END_TIME
#   DATA            an existing case to coarse-grain instead of running OpenFOAM
# OpenFOAM: Debian's `openfoam` package (ci/install_openfoam.sh). Its etc/bashrc is not needed (and broken);
# WM_PROJECT_DIR=/usr/share/openfoam is enough.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
name=chute
END_TIME=${END_TIME:-5}
WRITE_INTERVAL=${WRITE_INTERVAL:-0.25}
RUN_DIR=${RUN_DIR:-$here/run}
OUT_DIR=${OUT_DIR:-$here/out}
TIMES=${TIMES:-$(awk -v e="$END_TIME" 'BEGIN { printf "%g:%g", 0.65 * e, e }')}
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
# time-averaged 3-D fields on a uniform grid (cells of 1 d), VTK for ParaView: rho, phi, u, sigma, p, T, ...
demcg fields "$CASE" --times "$TIMES" --time-average --grid 10x50x3 --kernel gaussian --width 0.5d \
    -o "$OUT_DIR/fields"
# depth profile (averaged over x and z) as CSV, one row per bin: y, rho, phi, u_x, ..., sigma_xy, p, T, *_se
demcg profile "$CASE" --times "$TIMES" --axis y --bins 100 --kernel gaussian --width 0.5d \
    -o "$OUT_DIR/profile_y.csv"
# Bagnold fit u_x = A [h^1.5 - (h - y)^1.5] + U_min above the base of the flowing layer (y = 3 d = 0.015 m:
# the corrugation and the 2-3 static layers below); h from the density profile; also writes
# out/profile_y_bagnold.png
# the raw particle velocities averaged in the same slabs (the paper's "DEM" curve of Fig. 3b)
demcg particle-profile "$CASE" --times "$TIMES" --axis y --bins 100 -o "$OUT_DIR/particles_y.csv"
demcg fit bagnold "$OUT_DIR/profile_y.csv" --base 0.015 --raw "$OUT_DIR/particles_y.csv" --json \
    > "$OUT_DIR/bagnold.json"
set +x
echo "== outputs in $OUT_DIR"
