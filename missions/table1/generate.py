"""Write the Table I and Fig. 6 mission files: ``python missions/table1/generate.py``.

missions/table1/<density>_n<team>_<planner>_<std|fp>.toml and
missions/fig6/dense_n<team>_<planner>_<std|fp>_r<range>.toml, from
:func:`emulator.harness.bench_grid.write_mission_files` (the same missions
``fp-emulator bench`` runs).
"""

from pathlib import Path

from emulator.harness.bench_grid import write_mission_files

if __name__ == "__main__":
    paths = write_mission_files(Path(__file__).resolve().parent.parent)
    print(f"wrote {len(paths)} mission files")
