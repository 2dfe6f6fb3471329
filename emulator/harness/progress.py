"""The progress bar of a mission run, in simulated seconds (on stderr)."""

from __future__ import annotations

import sys
import time

from tqdm import tqdm

from emulator.clock import NS_PER_S
from fp_flight.mission import Mission


class Progress:
    """A tqdm bar to the mission's time limit (sim s) with coverage and speed vs real
    time; ``enabled=False`` draws nothing."""

    def __init__(self, mission: Mission, enabled: bool) -> None:
        self.bar = tqdm(total=round(mission.success.time_limit), unit="sim s",
                        disable=not enabled, file=sys.stderr, dynamic_ncols=True,
                        bar_format="{desc} {percentage:3.0f}%|{bar}| {n:.0f}/{total} sim s "
                                   "[{elapsed}] {postfix}")
        self.bar.set_description_str(mission.name)
        self.wall0 = time.perf_counter()

    def update(self, now_ns: int, coverage: float) -> None:
        """Mission time ``now_ns`` reached with team coverage ``coverage`` (0..1)."""
        t = now_ns / NS_PER_S
        self.bar.n = round(t)
        speed = t / max(time.perf_counter() - self.wall0, 1e-9)
        self.bar.set_postfix_str(f"coverage {coverage * 100:.1f}%, {speed:.1f}x real time")

    def close(self) -> None:
        self.bar.close()


__all__ = ["Progress"]
