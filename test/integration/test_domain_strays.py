"""A domain in which a participant is already present is never claimed (a real DDS participant)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from planar_robot.domains import (
    ENV,
    DomainError,
    claim_domain_id,
    claim_domain_ids,
    domains_in_use,
)
from planar_robot.processes import domain_env
from planar_robot.testing.fixtures import wait_for

STRAY = """
import sys
import rclpy
from rclpy.context import Context

ctx = Context()
rclpy.init(context=ctx, domain_id=int(sys.argv[1]))
node = rclpy.create_node('stray', context=ctx)
print('up', flush=True)
sys.stdin.readline()
node.destroy_node()
ctx.try_shutdown()
"""
"""A participant that is no claim's: a node in domain argv[1] until a line on stdin."""


def test_the_next_claim_skips_a_domain_with_a_stray_participant(
        monkeypatch: pytest.MonkeyPatch) -> None:
    with claim_domain_ids(2) as (stray_domain, free):
        stray = subprocess.Popen([sys.executable, '-c', STRAY, str(stray_domain)],
                                 env=domain_env(stray_domain), stdin=subprocess.PIPE,
                                 stdout=subprocess.PIPE, text=True)
        try:
            assert stray.stdout is not None and stray.stdout.readline() == 'up\n'
            wait_for(lambda: stray_domain in domains_in_use(), timeout=10)
        except BaseException:
            stray.kill()
            stray.wait()
            raise
    # Both released: the stray's domain is free of claims, not of participants.
    try:
        monkeypatch.setenv(ENV, f'{stray_domain},{free}')
        for _ in range(10):  # ids are tried in random order
            with claim_domain_id() as did:
                assert did == free
        monkeypatch.setenv(ENV, str(stray_domain))
        with pytest.raises(DomainError) as info, claim_domain_id():
            pass
        assert str(info.value).endswith(f'participants already in [{stray_domain}]')
    finally:
        stray.communicate('\n', timeout=10)
    wait_for(lambda: stray_domain not in domains_in_use(), timeout=10)  # gone with it
    with claim_domain_id() as did:
        assert did == stray_domain
