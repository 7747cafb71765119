"""ROS domain ids for the package's runs: the user's range, each claimed once, none in use.

An id is claimed with an exclusive lock file under ``LOCK_DIR``; an id is in use when this
host's UDP tables show a port of its domain (RTPS well-known port formula). Participants on
other hosts or on shared memory only are not seen. Standard library only: ids are claimed
before any ROS import.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
import contextlib
import fcntl
import os
from pathlib import Path
import random
import tempfile
from typing import IO

ENV = 'PLANAR_ROBOT_DOMAIN_IDS'
"""The domain ids the package's runs may use: ``20-39``, or a list such as ``5,7,40-49``."""
DOMAIN_IDS = range(1, 101)
"""The ids used when ``ENV`` is unset or empty."""
MAX_DOMAIN_ID = 232
"""The largest id whose RTPS ports fit in 16 bits (7400 + 250 * 232 + 261 < 65536)."""
LOCK_DIR = Path(tempfile.gettempdir()) / 'planar_robot_domains'
PORT_BASE = 7400
"""RTPS port formula ``PORT_BASE + DOMAIN_GAIN * domain + offset``: PB, DG."""
DOMAIN_GAIN = 250
PARTICIPANT_OFFSETS = (0, 1)
"""Offsets d0 and d2 (multicast); unicast ones are ``UNICAST_OFFSET`` and up."""
UNICAST_OFFSET = 10
UDP_TABLES = ('/proc/net/udp', '/proc/net/udp6')


class DomainError(RuntimeError):
    """No usable ROS domain id: a bad ``PLANAR_ROBOT_DOMAIN_IDS``, or none of them is free."""


def parse_domain_ids(text: str) -> list[int]:
    """The ids of a spec such as ``20-39`` or ``5,7,40-49``, in order, once; ``DomainError``."""
    ids: dict[int, None] = {}
    for part in text.split(','):
        first, sep, last = part.strip().partition('-')
        try:
            lo = int(first)
            hi = int(last) if sep else lo
        except ValueError:
            raise DomainError(f'{ENV}={text!r}: {part.strip()!r} is not an id or a range '
                              'first-last (e.g. 20-39)') from None
        if not 0 <= lo <= hi <= MAX_DOMAIN_ID:
            raise DomainError(f'{ENV}={text!r}: {part.strip()!r} is not within 0-{MAX_DOMAIN_ID}'
                              ' (first <= last)')
        ids.update(dict.fromkeys(range(lo, hi + 1)))
    return list(ids)


def domain_ids(environ: Mapping[str, str] | None = None) -> list[int]:
    """The ids the package's runs may use: ``ENV`` of ``environ`` (default ``os.environ``)."""
    text = (os.environ if environ is None else environ).get(ENV, '').strip()
    return parse_domain_ids(text) if text else list(DOMAIN_IDS)


def domain_of_port(port: int) -> int | None:
    """The domain whose participants bind UDP ``port`` (RTPS port formula), or None."""
    domain, offset = divmod(port - PORT_BASE, DOMAIN_GAIN)
    if port < PORT_BASE or domain > MAX_DOMAIN_ID:
        return None
    return domain if offset in PARTICIPANT_OFFSETS or offset >= UNICAST_OFFSET else None


def domains_in_use(tables: Iterable[str | os.PathLike[str]] = UDP_TABLES) -> set[int]:
    """Domains in which this network namespace has a DDS participant (``/proc/net/udp*``)."""
    ports: set[int] = set()
    for table in tables:
        try:
            lines = Path(table).read_text(encoding='ascii').splitlines()[1:]
        except OSError:  # no IPv6, or not Linux: nothing seen there
            continue
        for line in lines:
            fields = line.split()
            if len(fields) > 1 and ':' in fields[1]:
                ports.add(int(fields[1].rpartition(':')[2], 16))
    return {d for d in map(domain_of_port, ports) if d is not None}


@contextlib.contextmanager
def claim_domain_ids(count: int) -> Iterator[list[int]]:
    """Hold locks on ``count`` free ids of ``domain_ids()`` (random order), or ``DomainError``."""
    LOCK_DIR.mkdir(exist_ok=True)
    ids = domain_ids()
    busy = domains_in_use()
    candidates = [d for d in ids if d not in busy]
    random.shuffle(candidates)
    held: list[tuple[int, IO[str]]] = []
    try:
        for did in candidates:
            if len(held) == count:
                break
            fh = open(LOCK_DIR / f'{did}.lock', 'w')  # noqa: SIM115 (held for the block)
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                fh.close()
                continue
            held.append((did, fh))
        if len(held) < count:
            in_use = sorted(busy.intersection(ids))
            raise DomainError(
                f'fewer than {count} free ROS domain ids in {_describe(ids)} ({ENV}): '
                f'{len(held)} free, {len(candidates) - len(held)} claimed by other runs, '
                + (f'participants already in {in_use}' if in_use else 'none with participants'))
        yield [did for did, _ in held]
    finally:
        for _, fh in held:
            fcntl.flock(fh, fcntl.LOCK_UN)
            fh.close()


@contextlib.contextmanager
def claim_domain_id() -> Iterator[int]:
    """Hold an exclusive lock on one free ROS domain id for the block (``claim_domain_ids``)."""
    with claim_domain_ids(1) as ids:
        yield ids[0]


def _describe(ids: list[int]) -> str:
    """``ids`` as a short spec: ``1-100``, ``5,7,40-49``."""
    parts: list[str] = []
    for did in sorted(ids):
        if parts and parts[-1].rpartition('-')[2] == str(did - 1):
            parts[-1] = f'{parts[-1].partition("-")[0]}-{did}'
        else:
            parts.append(str(did))
    return ','.join(parts)
