"""Deviation table of demcg against every reference output in shared/data (MercuryCG, LAMMPS, LIGGGHTS).

Run as ``python tests/validation/report.py [DATA]`` (DATA: the shared data folder; default: ``../shared/data``
beside the repository, else ``/work/shared/data``). ``tests/validation/test_report.py`` runs it.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from demcg.kernels import Heaviside
from demcg.readers import lammps as lmp
from demcg.readers import mercury as merc
from demcg.validation import (
    LAMMPS_SYM,
    MERCURY_FIELDS,
    compare_mercurycg,
    deviation,
    lammps_atom_average_columns,
    lammps_chunk_columns,
    lammps_slab_grid,
    mean_sums,
    mercurycg_grid,
    normal_only,
    read_ave_chunk,
    read_ave_time,
    read_stat,
    stress_cartesian_columns,
    unit_masses,
)

REPO = Path(__file__).resolve().parents[2]


def default_data() -> Path | None:
    """``../shared/data`` beside the repository, else ``/work/shared/data``; None if neither exists."""
    for cand in (REPO.parent / "shared" / "data", Path("/work/shared/data")):
        if cand.is_dir():
            return cand
    return None


def report(data: str | Path) -> list[tuple[str, str, float, float]]:
    """Compare demcg with every reference output in ``data`` (shared/data): rows of
    (run, field, max relative deviation where not small, max |deviation| / max |reference|).

    """
    root = Path(data)
    rows: list[tuple[str, str, float, float]] = []
    chute = root / "mercury" / "chute"
    if (chute / "chute.data").is_file():
        snaps = list(merc.read_series(chute / "chute.data", merc.list_times(chute / "chute.data")))
        for path in sorted(chute.glob("chute.*.stat")):
            stat = read_stat(path)
            for name, dev in compare_mercurycg(stat, snaps, MERCURY_FIELDS + ("ParticleSize",)).items():
                rows.append((f"mercury {path.name}", name, dev.max_rel, dev.max_abs))
    lchute = root / "lammps" / "chute"
    if (lchute / "profile_sums_per_volume.txt").is_file():
        pat = lchute / "post" / "particles_*.dump"
        snaps = list(lmp.read_series(pat, lmp.list_times(pat)))
        grid = lammps_slab_grid(snaps[0], 0.005, 60)
        ours = lammps_chunk_columns(mean_sums(grid.deposit(s, Heaviside(), contacts="particles")
                                              for s in snaps))
        ref = read_ave_chunk(lchute / "profile_sums_per_volume.txt")[-1]
        for name in ref.names[3:]:
            dev = deviation(ours[name], ref[name])
            rows.append(("lammps profile_sums_per_volume", name, dev.max_rel, dev.max_abs))
        unit = mean_sums(grid.deposit(unit_masses(s), Heaviside(), contacts="particles") for s in snaps)
        avg = lammps_atom_average_columns(unit, grid)
        ref = read_ave_chunk(lchute / "profile_atom_averages.txt")[-1]
        for name in ("vx", "vy", "vz", "density/number"):
            dev = deviation(avg[name], ref[name])
            rows.append(("lammps profile_atom_averages", name, dev.max_rel, dev.max_abs))
        g160 = lammps_slab_grid(snaps[0], 0.005, 160)
        for which in ("avg5", "per_snapshot"):
            blocks = read_ave_time(lchute / f"stress_cartesian_{which}.txt")
            if which == "avg5":
                pairs = [(blocks[-1], snaps)]
            else:
                pairs = [(b, [s]) for b, s in zip(blocks, snaps, strict=True)]
            for k in ("c_sc[6]", "c_sc[7]", "c_sc[8]"):
                devs = []
                for blk, ss in pairs:
                    sc = stress_cartesian_columns(mean_sums(g160.deposit(normal_only(s), Heaviside())
                                                            for s in ss))
                    devs.append(deviation(sc[k], blk[k]))
                rows.append((f"lammps stress_cartesian_{which}", k, max(d.max_rel for d in devs),
                             max(d.max_abs for d in devs)))
    gchute = root / "liggghts" / "chute"
    if (gchute / "post").is_dir():
        pat = gchute / "post" / "particles_*.dump"
        snaps = list(lmp.read_series(pat, lmp.list_times(pat)))
        ours6 = np.zeros(6)
        ref6 = np.zeros(6)
        for s in snaps:
            box = mercurycg_grid("O", s.lower, s.upper)
            col = lammps_chunk_columns(box.deposit(s, Heaviside(), contacts="particles"))
            ours6 += np.array([col["v_c" + n][0] for n, _ in LAMMPS_SYM]) * float(np.prod(s.period))
            t = s.metadata["atom_stress"]["sa"]
            ref6 += np.array([t[:, a, b].sum() for _, (a, b) in LAMMPS_SYM])
        for q, (n, _) in enumerate(LAMMPS_SYM):
            r = float(ours6[q] / ref6[q] - 1.0)
            rows.append(("liggghts whole-box virial vs c_sa (5 snapshots)", "sigma_" + n, r, abs(r)))
    return rows



def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    data = Path(args[0]) if args else default_data()
    if data is None:
        print("no shared data folder: give its path", file=sys.stderr)
        return 2
    rows = report(data)
    width = max((len(r[0]) for r in rows), default=10)
    print(f"{'run':<{width}}  {'field':<16}  {'max rel (not small)':>19}  {'max |d|/max|ref|':>16}")
    for run, name, rel, ab in rows:
        print(f"{run:<{width}}  {name:<16}  {rel:>19.2e}  {ab:>16.2e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
