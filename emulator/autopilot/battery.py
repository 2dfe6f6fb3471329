"""Coulomb-counting battery: charge in mAh, voltage from a linear per-cell curve with
internal-resistance sag."""

from __future__ import annotations

from dataclasses import dataclass

CELL_RESISTANCE_OHM = 0.004


@dataclass(kw_only=True)
class Battery:
    """State of one pack. ``remaining`` is a fraction 0..1; current in A; voltage in V."""

    capacity_mah: float
    cells: int
    v_full: float = 4.2
    v_empty: float = 3.3
    remaining: float = 1.0
    consumed_mah: float = 0.0
    current_a: float = 0.0

    def step(self, h: float, current_a: float) -> None:
        """Draw ``current_a`` amps for ``h`` seconds."""
        self.current_a = current_a
        used = current_a * h / 3.6  # mAh
        self.consumed_mah += used
        if self.capacity_mah > 0:
            self.remaining = max(0.0, self.remaining - used / self.capacity_mah)

    @property
    def voltage(self) -> float:
        cell = self.v_empty + (self.v_full - self.v_empty) * self.remaining
        return max(0.0, self.cells * cell - self.current_a * CELL_RESISTANCE_OHM * self.cells)

    @property
    def cell_voltage(self) -> float:
        return self.voltage / max(1, self.cells)
