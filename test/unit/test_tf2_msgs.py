"""tf2_msgs/TFMessage as rclpy sees it is ROS 2 Jazzy's: same definition, hash and CDR bytes.

In the pip world it is the copy `make setup` generates (interfaces/tf2_msgs); on a ROS 2
install it is geometry2's own. Either way these must hold.
"""

from __future__ import annotations

import json
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore

from planar_robot import adapters

JAZZY = get_typestore(Stores.ROS2_JAZZY)
TF = 'tf2_msgs/msg/TFMessage'


def test_type_hash_is_jazzy_s() -> None:
    described = json.loads((Path(get_package_share_directory('tf2_msgs')) / 'msg'
                            / 'TFMessage.json').read_text())
    hashes = {t['type_name']: t['hash_string'] for t in described['type_hashes']}
    assert hashes[TF] == JAZZY.hash_rihs01(TF)
    assert hashes[TF].startswith('RIHS01_e369d0f0')


def test_cdr_bytes_read_back_by_an_independent_decoder() -> None:
    from tf2_msgs.msg import TFMessage

    links = [adapters.pose_to_transform([1.5, -2.0, 0.7], 'odom', 'base_link', 12_345_678_901),
             adapters.pose_to_transform([0.2, 0.0, 3.0], 'base_link', 'laser', 5)]
    raw = serialize_message(TFMessage(transforms=links))
    decoded = JAZZY.deserialize_cdr(raw, TF)
    assert [(t.header.frame_id, t.child_frame_id) for t in decoded.transforms] == [
        ('odom', 'base_link'), ('base_link', 'laser')]
    assert decoded.transforms[0].header.stamp.sec == 12
    assert decoded.transforms[0].header.stamp.nanosec == 345_678_901
    assert decoded.transforms[0].transform.translation.x == 1.5
    assert decoded.transforms[1].transform.rotation.z == links[1].transform.rotation.z
    # and rosbags' bytes decode in rclpy
    back = deserialize_message(bytes(JAZZY.serialize_cdr(decoded, TF)), TFMessage)
    assert back == TFMessage(transforms=links)
