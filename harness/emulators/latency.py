"""Latency, jitter, loss and reordering of a link, in simulated time.

A `DelayLine` is the gymnasium-style wrapper that every link shares: items go in with
the time they were sent and come out once the link's delay has passed on the injected
clock. The TCP shims (sigma.7 frames) and the bus shim (CAN frames) both use it, so a
scenario configures every link with the same `LinkImpairment` knobs.
"""
from __future__ import annotations

import heapq
from typing import Generic, TypeVar

import numpy as np
from pydantic import ConfigDict, Field

from harness.schema import FileModel

T = TypeVar("T")


class LinkImpairment(FileModel):
    """What a link does to the traffic through it. Defaults: the paper's 50 ms, nothing else."""

    model_config = ConfigDict(frozen=True)

    delay: float = Field(0.050, ge=0.0, description="one-way delay in s (paper: 50 ms)")
    jitter: float = Field(0.0, ge=0.0, description="std of a Gaussian added to the delay, s")
    loss: float = Field(0.0, ge=0.0, le=1.0, description="probability that an item is dropped")
    reorder: float = Field(
        0.0, ge=0.0, le=1.0,
        description="probability that an item is held one extra period and so overtaken",
    )
    reorder_hold: float = Field(0.002, ge=0.0, description="extra hold of a reordered item, s")
    retransmit: float = Field(
        0.200, ge=0.0, description="on a stream link, how late a lost segment arrives (Linux's minimum RTO), s",
    )


class DelayLine(Generic[T]):
    """A seeded queue that releases items once their (impaired) delay has elapsed.

    A datagram link (`stream=False`: the CAN shim, the camera feed) may lose items, and
    with jitter or reordering later items may overtake earlier ones. A stream link
    (`stream=True`: TCP) never loses or reorders: a lost segment arrives `retransmit`
    late, and every item waits for the one before it (head-of-line blocking), so jitter
    and reordering show as bursts of late items, as they do on TCP.
    """

    def __init__(self, impairment: LinkImpairment | None = None, seed: int = 0, stream: bool = False) -> None:
        self.impairment = impairment or LinkImpairment()
        self.stream = stream
        self._last_release_ns = -1
        self._rng = np.random.default_rng(seed)
        self._heap: list[tuple[int, int, T]] = []  # (release ns, push count, item): unique keys, C compares
        self._count = 0
        self.dropped = 0
        self.retransmitted = 0
        self.reordered = 0

    def push(self, now: float, item: T) -> None:
        imp = self.impairment
        delay = imp.delay
        if imp.loss and self._rng.random() < imp.loss:
            if not self.stream:
                self.dropped += 1
                return
            self.retransmitted += 1
            delay += imp.retransmit
        if imp.jitter:
            delay = max(0.0, delay + self._rng.normal(0.0, imp.jitter))
        if imp.reorder and self._rng.random() < imp.reorder:
            delay += imp.reorder_hold
            self.reordered += 1
        self._count += 1
        release_ns = round((now + delay) * 1e9)
        if self.stream:
            release_ns = self._last_release_ns = max(release_ns, self._last_release_ns)
        heapq.heappush(self._heap, (release_ns, self._count, item))

    def pop_due(self, now: float) -> list[T]:
        """Every item whose release time is at or before `now`, in release order."""
        now_ns = round(now * 1e9)
        due: list[T] = []
        heap = self._heap
        while heap and heap[0][0] <= now_ns:
            due.append(heapq.heappop(heap)[2])
        return due

    def __len__(self) -> int:
        return len(self._heap)
