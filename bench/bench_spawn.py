"""What a domain claim and a process start cost the demo and the tests.

Prints the time of one ``claim_domain_id`` (lock file plus the look at ``/proc/net/udp*``
for participants already in a domain), of that look alone, and of one process start
(``/bin/true``) from a process holding ``--ballast`` MB (a test run's size): plain
``subprocess.Popen``, ``die_with_parent`` through ``setpriv --pdeathsig`` (what the package
uses), and ``die_with_parent`` through its ``preexec_fn`` fallback (fork instead of vfork).
Medians of ``--repeat`` runs; ratios against plain Popen. Nothing is asserted.

    python bench/bench_spawn.py [--repeat 30] [--ballast 200]
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
import statistics
import subprocess
import time

from planar_robot import processes
from planar_robot.domains import claim_domain_id, domains_in_use


def median_ms(run: Callable[[], object], repeat: int) -> float:
    """The median wall time of ``run()`` in ms (a started process is waited for afterwards)."""
    result = run()  # warm-up, not counted
    if isinstance(result, subprocess.Popen):
        result.wait()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        result = run()
        times.append(time.perf_counter() - start)
        if isinstance(result, subprocess.Popen):
            result.wait()
    return statistics.median(times) * 1e3


def claim() -> None:
    with claim_domain_id():
        pass


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeat', type=int, default=30)
    parser.add_argument('--ballast', type=int, default=200, help='MB held while starting')
    args = parser.parse_args()
    print(f'claim_domain_id: {median_ms(claim, args.repeat):.2f} ms; the look alone '
          f'(domains_in_use): {median_ms(domains_in_use, args.repeat):.2f} ms')
    ballast = bytearray(args.ballast * 2**20)  # touched: its pages are the process's
    argv = ['/bin/true']
    plain = median_ms(lambda: subprocess.Popen(argv), args.repeat)
    print(f'start from {args.ballast} MB, plain Popen: {plain:.2f} ms')
    if processes.SETPRIV is not None:
        ms = median_ms(lambda: processes.die_with_parent(argv), args.repeat)
        print(f'  die_with_parent (setpriv): {ms:.2f} ms ({ms / plain:.1f}x)')
    setpriv, processes.SETPRIV = processes.SETPRIV, None
    try:
        ms = median_ms(lambda: processes.die_with_parent(argv), args.repeat)
    finally:
        processes.SETPRIV = setpriv
    print(f'  die_with_parent (preexec_fn fallback): {ms:.2f} ms ({ms / plain:.1f}x)')
    del ballast


if __name__ == '__main__':
    main()
