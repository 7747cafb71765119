"""Domain ids: the user's range from PLANAR_ROBOT_DOMAIN_IDS, and domains seen in use."""

from __future__ import annotations

from pathlib import Path

import pytest

from planar_robot import domains
from planar_robot.domains import (
    ENV,
    DomainError,
    claim_domain_ids,
    domain_ids,
    domain_of_port,
    domains_in_use,
    parse_domain_ids,
)


@pytest.mark.parametrize(('text', 'ids'), [
    ('20-39', list(range(20, 40))), ('42', [42]), ('0', [0]), ('232', [232]),
    ('5,7,40-42', [5, 7, 40, 41, 42]), (' 3 - 4 , 9 ', [3, 4, 9]), ('4-4', [4]),
    ('7,5-8', [7, 5, 6, 8]),
])
def test_a_spec_is_ids_and_inclusive_ranges(text: str, ids: list[int]) -> None:
    assert parse_domain_ids(text) == ids


@pytest.mark.parametrize(('text', 'message'), [
    ('x', "'x' is not an id or a range"), ('20-', "'20-' is not an id"),
    ('1,,2', "'' is not an id"), ('39-20', "'39-20' is not within 0-232"),
    ('233', "'233' is not within"), ('-1', "'-1' is not an id"), ('1.5', "'1.5' is not"),
])
def test_a_bad_spec_names_the_variable_and_the_part(text: str, message: str) -> None:
    with pytest.raises(DomainError, match=f'^{ENV}=') as info:
        parse_domain_ids(text)
    assert message in str(info.value)


def test_unset_or_empty_is_1_to_100() -> None:
    assert domain_ids({}) == domain_ids({ENV: '  '}) == list(range(1, 101))
    assert domain_ids({ENV: '20-21'}) == [20, 21]


@pytest.mark.parametrize(('port', 'domain'), [
    (7400, 0), (7401, 0), (7410, 0), (7411, 0), (7412, 0), (7649, 0), (7650, 1),
    (7400 + 250 * 122 + 10, 122), (7400 + 250 * 232 + 11, 232),
    (7402, None), (7409, None), (7399, None), (7000, None), (7400 + 250 * 233, None),
])
def test_ports_map_to_domains_by_the_rtps_formula(port: int, domain: int | None) -> None:
    assert domain_of_port(port) == domain


UDP = """\
   sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid  timeout inode
 1230: 00000000:9416 00000000:0000 07 00000000:00000000 00:00000000 00000000     0        0 12075
 1231: 00000000:9417 00000000:0000 07 00000000:00000000 00:00000000 00000000     0        0 12076
 3088: 00000000:1B58 00000000:0000 07 00000000:00000000 00:00000000 00000000     0        0 12079
"""
"""A participant of domain 122 (unicast ports 37910, 37911) and a socket on port 7000."""
UDP6 = """\
  sl  local_address                         remote_address                        st
   0: 00000000000000000000000000000000:1CF2 00000000000000000000000000000000:0000 07
"""
"""Port 7410: domain 0's first unicast metatraffic port."""


def test_domains_in_use_are_read_from_the_udp_tables(tmp_path: Path) -> None:
    (tmp_path / 'udp').write_text(UDP)
    (tmp_path / 'udp6').write_text(UDP6)
    tables = [tmp_path / 'udp', tmp_path / 'udp6', tmp_path / 'missing']
    assert domains_in_use(tables) == {0, 122}


def test_a_domain_in_use_is_never_claimed(monkeypatch: pytest.MonkeyPatch,
                                          tmp_path: Path) -> None:
    monkeypatch.setattr(domains, 'LOCK_DIR', tmp_path)
    monkeypatch.setattr(domains, 'domains_in_use', lambda: {11, 13})
    monkeypatch.setenv(ENV, '10-13')
    for _ in range(20):  # the order is random
        with claim_domain_ids(2) as ids:
            assert sorted(ids) == [10, 12]
    with pytest.raises(DomainError) as info, claim_domain_ids(3):
        pass
    assert str(info.value) == (f'fewer than 3 free ROS domain ids in 10-13 ({ENV}): 2 free, '
                               '0 claimed by other runs, participants already in [11, 13]')


def test_the_range_is_read_at_each_claim(monkeypatch: pytest.MonkeyPatch,
                                         tmp_path: Path) -> None:
    monkeypatch.setattr(domains, 'LOCK_DIR', tmp_path)
    monkeypatch.setattr(domains, 'domains_in_use', set)
    monkeypatch.setenv(ENV, '200')
    with claim_domain_ids(1) as ids:
        assert ids == [200]
        monkeypatch.setenv(ENV, '200-201')
        with claim_domain_ids(1) as more:
            assert more == [201]
    monkeypatch.setenv(ENV, 'nine')
    with pytest.raises(DomainError, match="'nine' is not an id"), claim_domain_ids(1):
        pass
