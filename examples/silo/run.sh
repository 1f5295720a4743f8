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
# OpenFOAM: Debian's `openfoam` package (ci/install_system.sh). Its etc/bashrc is not needed (and broken);
# WM_PROJECT_DIR=/usr/share/openfoam is enough.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
name=silo
END_TIME=${END_TIME:-2}
WRITE_INTERVAL=${WRITE_INTERVAL:-0.1}
RUN_DIR=${RUN_DIR:-$here/run}
OUT_DIR=${OUT_DIR:-$here/out}
TIMES=${TIMES:-$(awk -v e="$END_TIME" 'BEGIN { printf "%g:%g", 0.8 * e, e }')}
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
demcg fit janssen "$OUT_DIR/profile_y.csv" --silo-width 0.075 --json > "$OUT_DIR/janssen.json"
set +x
echo "== outputs in $OUT_DIR"
