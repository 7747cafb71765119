"""Domain id claims are exclusive across processes; children stay on loopback."""

from __future__ import annotations

import subprocess
import sys

from planar_robot.processes import claim_domain_id, claim_domain_ids, domain_env

HOLD = """
import sys, time
from planar_robot.processes import claim_domain_ids
with claim_domain_ids(int(sys.argv[1])) as ids:
    print(' '.join(map(str, ids)), flush=True)
    sys.stdin.readline()
"""


def test_claims_in_another_process_are_never_handed_out_again() -> None:
    holder = subprocess.Popen([sys.executable, '-c', HOLD, '30'], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        held = {int(v) for v in holder.stdout.readline().split()}
        assert len(held) == 30
        with claim_domain_ids(30) as mine:
            assert len(set(mine)) == 30
            assert not held & set(mine)
    finally:
        holder.communicate('\n', timeout=10)


def test_nested_claims_differ_and_env_is_loopback() -> None:
    with claim_domain_id() as a, claim_domain_id() as b:
        assert a != b
        env = domain_env(a, {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'})
        assert env['ROS_DOMAIN_ID'] == str(a)
        assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
