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
# OpenFOAM: Debian's `openfoam` package (ci/install_system.sh). Its etc/bashrc is not needed (and broken);
# WM_PROJECT_DIR=/usr/share/openfoam is enough.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
name=chute
END_TIME=${END_TIME:-5}
WRITE_INTERVAL=${WRITE_INTERVAL:-0.25}
RUN_DIR=${RUN_DIR:-$here/run}
OUT_DIR=${OUT_DIR:-$here/out}
TIMES=${TIMES:-$(awk -v e="$END_TIME" 'BEGIN { printf "%g:%g", 0.65 * e, e }')}
# shellcheck source=../run_openfoam.sh
source "$here/../run_openfoam.sh"

# -------------------------------------------------------------------------------------------- demcg
mkdir -p "$OUT_DIR"
if ! command -v demcg >/dev/null 2>&1; then
    echo "error: demcg not on PATH (pip install -e . in the repository root)" >&2
    exit 1
fi
set -x
demcg info "$CASE" --times "$TIMES" --check-forces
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
