"""The mission harness: the only part of ``emulator`` that imports ``fp_flight``.

It turns a mission file into emulator objects and runs fp_flight agents against them.
Layers (a module imports only the ones above it, never a sibling on its own line):

- :mod:`~emulator.harness.setup` (mission -> world, homes, sensor, vehicle configs),
  :mod:`~emulator.harness.summary` (the run summary, the truth log),
  :mod:`~emulator.harness.progress` (the progress bar);
- :mod:`~emulator.harness.lockstep` (``fp-emulator run``: one process, simulated clock),
  :mod:`~emulator.harness.realtime` (``fp-emulator run --realtime``: agent processes);
- :mod:`~emulator.harness.bench_grid`, :mod:`~emulator.harness.bench_tables` and
  :mod:`~emulator.harness.bench` (``fp-emulator bench``: the Table I grid of lockstep runs);
- :mod:`~emulator.harness.run_cli` (``fp-emulator run``'s command).
"""
