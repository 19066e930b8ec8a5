"""One topic-name rule for the sim's bag writer, the console's recorder/replay and rollid."""

import pytest

from amphib_dynamics.topic_names import resolve_topic


@pytest.mark.parametrize(('name', 'namespace', 'expected'), [
    ('vehicle/odom', '/', '/vehicle/odom'),          # root namespace
    ('vehicle/odom', '', '/vehicle/odom'),           # rclpy's empty namespace = root
    ('vehicle/odom', '/veh1', '/veh1/vehicle/odom'),
    ('vehicle/odom', '/veh1/', '/veh1/vehicle/odom'),  # trailing slash: same namespace
    ('vehicle/odom', '/fleet/veh1', '/fleet/veh1/vehicle/odom'),
    ('/clock', '/veh1', '/clock'),                   # absolute: the namespace does not apply
    ('/veh2/imu/data', '/veh1', '/veh2/imu/data'),
])
def test_resolve_topic(name: str, namespace: str, expected: str) -> None:
    assert resolve_topic(name, namespace) == expected


def test_relative_and_absolute_recordings_name_one_topic() -> None:
    # sim --batch / the trial writer record 'vehicle/odom', ros2 bag '/vehicle/odom'
    assert resolve_topic('vehicle/odom') == resolve_topic('/vehicle/odom')
