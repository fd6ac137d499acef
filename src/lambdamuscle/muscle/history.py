"""A time-stamped ring buffer of per-quadrature-point values (the stretch history that the
delayed stretch reflex reads), with linear interpolation in time.

values[i] is a 1D NumPy array (the local quadrature-point values of a quadrature-space
function) at time times[i]. Samples older than the horizon needed by the delay are
overwritten; the buffer grows only when the step size shrinks below what its capacity covers.
"""

from __future__ import annotations

import numpy as np


class HistoryBuffer:
    def __init__(self, n_values: int, capacity: int = 16):
        self.n = int(n_values)
        self.times = np.full(capacity, np.nan)
        self.values = np.zeros((capacity, self.n))
        self.count = 0
        self.head = 0  # index of the oldest sample

    @property
    def capacity(self) -> int:
        return len(self.times)

    def _ordered(self) -> tuple[np.ndarray, np.ndarray]:
        idx = (self.head + np.arange(self.count)) % self.capacity
        return self.times[idx], idx

    def latest_time(self) -> float:
        if self.count == 0:
            raise IndexError("empty history")
        return float(self.times[(self.head + self.count - 1) % self.capacity])

    def push(self, t: float, values: np.ndarray, horizon: float = np.inf) -> None:
        """Append the sample at t (t increasing); drop samples no longer needed to
        interpolate at times >= t - horizon."""
        if self.count and t <= self.latest_time():
            raise ValueError(f"history: time {t} does not follow {self.latest_time()}")
        # drop the oldest while the next-oldest still covers t - horizon
        while self.count >= 2:
            t_second = self.times[(self.head + 1) % self.capacity]
            if t_second <= t - horizon:
                self.head = (self.head + 1) % self.capacity
                self.count -= 1
            else:
                break
        if self.count == self.capacity:
            times, idx = self._ordered()
            vals = self.values[idx]
            cap = 2 * self.capacity
            self.times = np.full(cap, np.nan)
            self.values = np.zeros((cap, self.n))
            self.times[: self.count] = times
            self.values[: self.count] = vals
            self.head = 0
        slot = (self.head + self.count) % self.capacity
        self.times[slot] = t
        self.values[slot] = values
        self.count += 1

    def value_and_slope(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Linear interpolation at t and the slope of the segment that holds t. Before the
        first sample: the first value, slope 0; after the last: the last value, slope 0."""
        if self.count == 0:
            raise IndexError("empty history")
        times, idx = self._ordered()
        if t <= times[0] or self.count == 1:
            return self.values[idx[0]].copy(), np.zeros(self.n)
        if t >= times[-1]:
            return self.values[idx[-1]].copy(), np.zeros(self.n)
        j = int(np.searchsorted(times, t, side="right")) - 1
        t0, t1 = times[j], times[j + 1]
        v0, v1 = self.values[idx[j]], self.values[idx[j + 1]]
        w = (t - t0) / (t1 - t0)
        return (1.0 - w) * v0 + w * v1, (v1 - v0) / (t1 - t0)

    def save(self) -> dict:
        times, idx = self._ordered()
        return {"times": times.copy(), "values": self.values[idx].copy()}

    def restore(self, state: dict) -> None:
        times, values = state["times"], state["values"]
        cap = max(self.capacity, len(times))
        self.times = np.full(cap, np.nan)
        self.values = np.zeros((cap, self.n))
        self.times[: len(times)] = times
        self.values[: len(times)] = values
        self.head = 0
        self.count = len(times)
