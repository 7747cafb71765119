"""The queue of scans waiting for frames and the lookup at a scan's beam times (core)."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest

from planar_robot.frames import FrameGraph
from planar_robot.scan_chain import (
    BAD,
    EXPIRED,
    TOO_OLD,
    FrameQueue,
    NeverReady,
    lookup_scan,
    scan_stamps,
)

S = 1_000_000_000


def graph() -> FrameGraph:
    """``odom -> base_link`` sampled at 1 s and 2 s (moving along x), the mount static."""
    g = FrameGraph()
    g.set_transform('odom', 'base_link', 1 * S, [0.0, 0.0, 0.0])
    g.set_transform('odom', 'base_link', 2 * S, [1.0, 0.0, 0.0])
    g.set_transform('base_link', 'laser', 0, [0.2, 0.0, np.pi], static=True)
    return g


class Run:
    """One ``process`` call's outcomes: the items ready and the ones dropped, in order."""

    def __init__(self, g: FrameGraph) -> None:
        self.graph = g
        self.ready: list[int] = []
        self.dropped: list[tuple[int, str]] = []

    def attempt(self, stamp: int) -> np.ndarray:
        if stamp < 0:
            raise NeverReady(f'bad stamp {stamp}')
        return lookup_scan(self.graph, 'odom', 'laser', stamp, 3, 0.1)

    def process(self, queue: FrameQueue[int], now: int) -> None:
        queue.process(now, self.attempt, lambda item, _: self.ready.append(item),
                      lambda item, kind, _: self.dropped.append((item, kind)))


def test_scan_stamps_are_the_stamp_or_one_per_beam() -> None:
    assert scan_stamps(5 * S, 3, 0.0) == 5 * S
    assert_array_equal(scan_stamps(5 * S, 3, 0.25), [5 * S, 5 * S + S // 4, 5 * S + S // 2])
    assert_array_equal(scan_stamps(5 * S, 2, -0.5), [5 * S, 5 * S - S // 2])


def test_lookup_scan_is_the_lookup_at_its_times() -> None:
    g = graph()
    one = lookup_scan(g, 'odom', 'laser', 3 * S // 2, 3, 0.0)
    assert_allclose(one, g.lookup('odom', 'laser', 3 * S // 2), rtol=0, atol=0)
    each = lookup_scan(g, 'odom', 'laser', 3 * S // 2, 3, 0.1)
    assert each.shape == (3, 3, 3)
    assert_allclose(each[2], g.lookup('odom', 'laser', 17 * S // 10), rtol=0, atol=0)
    with pytest.raises(ValueError, match='finite'):
        lookup_scan(g, 'odom', 'laser', 3 * S // 2, 3, float('nan'))


def test_ready_items_go_in_order_the_others_wait_until_their_deadline() -> None:
    run = Run(graph())
    queue: FrameQueue[int] = FrameQueue(size=5, wait_ns=S)
    for stamp in (3 * S // 2, 19 * S // 10, 12 * S // 10):  # the second ends past 2 s
        assert queue.push(stamp, since_ns=10 * S) is None
    run.process(queue, 10 * S)
    assert run.ready == [3 * S // 2, 12 * S // 10] and run.dropped == [] and len(queue) == 1
    run.process(queue, 11 * S - 1)  # waited 1 s less 1 ns
    assert run.dropped == [] and len(queue) == 1
    run.process(queue, 11 * S)
    assert run.dropped == [(19 * S // 10, EXPIRED)] and len(queue) == 0


def test_older_than_the_chain_and_never_ready_go_at_once() -> None:
    run = Run(graph())
    queue: FrameQueue[int] = FrameQueue(size=5, wait_ns=100 * S)
    queue.push(S // 2, 0)   # before the first sample: the chain will never cover it
    queue.push(-1, 0)       # NeverReady
    queue.push(3 * S, 0)    # past the last sample: may be covered later
    run.process(queue, 0)
    assert run.dropped == [(S // 2, TOO_OLD), (-1, BAD)] and len(queue) == 1


def test_a_full_queue_pushes_out_the_oldest_with_its_last_error() -> None:
    run = Run(FrameGraph())
    queue: FrameQueue[int] = FrameQueue(size=2, wait_ns=S)
    queue.push(1, 0)
    run.process(queue, 0)  # no frames at all: it waits, with the reason
    queue.push(2, 0)       # never tried: no error yet
    assert queue.push(3, 0) == (1, "unknown frame 'laser' (known: none yet)")
    assert queue.push(4, 0) == (2, '')
    assert len(queue) == 2
    run.process(queue, S)
    assert run.dropped == [(3, EXPIRED), (4, EXPIRED)]
    queue.push(5, 0)
    queue.clear()
    assert len(queue) == 0
    with pytest.raises(ValueError, match='size'):
        FrameQueue(0, S)
