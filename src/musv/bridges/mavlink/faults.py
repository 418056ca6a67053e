"""Faults of a radio link and of a position fix, injected reproducibly (seeded).

:class:`FaultConfig` holds what to inject; :class:`FaultInjector` makes the
decisions, packet by packet, from one seeded random generator, with no
sockets involved, so the network loop stays thin and the faults are testable
on their own. All times are simulated seconds (at ``--speedup K`` a latency of
0.2 s lasts 0.2 / K s of wall-clock time), so that a faster-than-real-time
run sees the same world, only sooner.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class FaultConfig:
    """Faults to inject; the default is a perfect link and an exact fix.

    Attributes:
        loss: probability of dropping each packet, outgoing and incoming alike, in [0, 1].
        latency_s: delay of every outgoing packet [s] (>= 0).
        dead_after_s: time after which the link carries nothing either way [s];
            ``None``: never.
        position_noise_m: standard deviation of the Gaussian noise added to
            each horizontal axis of every reported position [m] (>= 0).
        seed: seed of the random generator behind loss and noise.
    """

    loss: float = 0.0
    latency_s: float = 0.0
    dead_after_s: float | None = None
    position_noise_m: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        """Check every fault: loss in [0, 1], latency, dead-after time and noise finite and >= 0."""
        if not (math.isfinite(self.loss) and 0.0 <= self.loss <= 1.0):
            raise ValueError(f"loss: expected a probability in [0, 1], got {self.loss}")
        if not (math.isfinite(self.latency_s) and self.latency_s >= 0.0):
            raise ValueError(f"latency: expected a finite value >= 0 [s], got {self.latency_s}")
        if self.dead_after_s is not None and not (
                math.isfinite(self.dead_after_s) and self.dead_after_s >= 0.0):
            raise ValueError(f"dead-after: expected a finite value >= 0 [s], got {self.dead_after_s}")
        if not (math.isfinite(self.position_noise_m) and self.position_noise_m >= 0.0):
            raise ValueError(
                f"position noise: expected a finite value >= 0 [m], got {self.position_noise_m}")


@dataclass
class FaultCounters:
    """What the injector did so far (reported by the CLI when it stops)."""

    sent: int = 0
    dropped_out: int = 0
    received: int = 0
    dropped_in: int = 0
    dead: int = 0


@dataclass
class FaultInjector:
    """Decides the fate of each packet; holds delayed outgoing packets until they are due.

    Attributes:
        config: the faults.
        counters: running totals.
    """

    config: FaultConfig
    counters: FaultCounters = field(default_factory=FaultCounters)

    def __post_init__(self) -> None:
        """Seed the random generator and start with no packet held."""
        self._rng = np.random.default_rng(self.config.seed)
        self._queue: list[tuple[float, int, bytes]] = []
        self._order = 0  # keeps packets due at the same time in the order they were sent

    def is_dead(self, now: float) -> bool:
        """True once the link is dead at simulated time ``now`` [s]."""
        return self.config.dead_after_s is not None and now >= self.config.dead_after_s

    def accept_incoming(self, now: float) -> bool:
        """Whether a packet received at ``now`` [s] gets through."""
        if self.is_dead(now):
            self.counters.dead += 1
            return False
        if self._lost():
            self.counters.dropped_in += 1
            return False
        self.counters.received += 1
        return True

    def submit(self, packet: bytes, now: float) -> None:
        """Hand an encoded outgoing packet to the link at ``now`` [s]; it is dropped or queued."""
        if self.is_dead(now):
            self.counters.dead += 1
            return
        if self._lost():
            self.counters.dropped_out += 1
            return
        heapq.heappush(self._queue, (now + self.config.latency_s, self._order, packet))
        self._order += 1

    def due(self, now: float) -> list[bytes]:
        """Outgoing packets whose delay has passed at ``now`` [s], oldest first.

        A packet still queued when the link dies is lost with it.
        """
        out: list[bytes] = []
        while self._queue and self._queue[0][0] <= now:
            _, _, packet = heapq.heappop(self._queue)
            if self.is_dead(now):
                self.counters.dead += 1
                continue
            out.append(packet)
            self.counters.sent += 1
        return out

    def next_due(self) -> float | None:
        """Simulated time [s] at which the next queued packet is due, or ``None``."""
        return self._queue[0][0] if self._queue else None

    def position_noise(self) -> tuple[float, float]:
        """Noise to add to one reported position, (north, east) [m]."""
        sigma = self.config.position_noise_m
        if sigma == 0.0:
            return 0.0, 0.0
        n, e = self._rng.normal(0.0, sigma, size=2)
        return float(n), float(e)

    def _lost(self) -> bool:
        p = self.config.loss
        return p > 0.0 and bool(self._rng.random() < p)
