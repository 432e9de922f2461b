"""DelayLine on a datagram link and on a stream (TCP) link, in simulated time (harness side)."""
from __future__ import annotations

from harness.emulators.latency import DelayLine, LinkImpairment


def _release_times(line: DelayLine[int], n: int, period: float = 0.001) -> dict[int, float]:
    """Push item k at k ms; the simulated time each item comes out."""
    out: dict[int, float] = {}
    for k in range(n + 400):
        now = k * period
        if k < n:
            line.push(now, k)
        for item in line.pop_due(now):
            out[item] = now
    return out


def test_a_stream_link_keeps_order_under_jitter_that_reorders_datagrams():
    jittery = LinkImpairment(delay=0.050, jitter=0.010)
    datagram = _release_times(DelayLine(jittery, seed=3), 500)
    stream = _release_times(DelayLine(jittery, seed=3, stream=True), 500)
    overtaken = sum(datagram[k + 1] < datagram[k] for k in range(499))
    assert overtaken > 50  # the same jitter does reorder datagrams
    assert all(stream[k + 1] >= stream[k] for k in range(499))
    assert all(stream[k] >= k * 0.001 for k in range(500))  # never early
    late = [stream[k] - k * 0.001 for k in range(500)]
    assert min(late) >= 0.020 and max(late) > 0.070  # bursts of late items, as on TCP


def test_a_lost_segment_arrives_a_retransmission_late_and_holds_the_ones_behind_it():
    lossy = LinkImpairment(delay=0.050, loss=0.01)
    line = DelayLine(lossy, seed=5, stream=True)
    out = _release_times(line, 300)
    assert len(out) == 300 and line.dropped == 0 and line.retransmitted >= 1
    first_lost = min(k for k in range(300) if out[k] - k * 0.001 > 0.2)
    assert round(out[first_lost] - first_lost * 0.001, 6) == 0.250  # 50 ms + the 200 ms RTO
    assert out[first_lost + 1] == out[first_lost]  # head-of-line blocking


def test_a_datagram_link_loses_items():
    line = DelayLine(LinkImpairment(delay=0.0, loss=0.2), seed=1)
    out = _release_times(line, 1000)
    assert line.dropped == 1000 - len(out) and 150 < line.dropped < 250
