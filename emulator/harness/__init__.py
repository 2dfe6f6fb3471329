"""The mission harness: the only part of ``emulator`` that imports ``fp_flight``.

It turns a mission file into emulator objects and runs fp_flight agents against them.
In layers; a module imports only modules of the layers above it (no cycles, lazy imports
included):

1. :mod:`~emulator.harness.setup` (mission -> world, homes, sensor, vehicle configs),
   :mod:`~emulator.harness.summary` (the run summary, the truth log),
   :mod:`~emulator.harness.progress` (the progress bar),
   :mod:`~emulator.harness.bench_grid` (the Table I / Fig. 6 cells and mission files);
2. :mod:`~emulator.harness.lockstep` (one process on a simulated clock),
   :mod:`~emulator.harness.realtime` (agent processes against a served fleet),
   :mod:`~emulator.harness.bench_tables` (the grid's CSV and markdown);
3. :mod:`~emulator.harness.bench` (``fp-emulator bench``: the grid of lockstep runs),
   :mod:`~emulator.harness.run_cli` (``fp-emulator run [--realtime]``).
"""
