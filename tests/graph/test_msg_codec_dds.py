# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The fixed-layout CDR codec over Fast DDS: what a subscriber receives is the codec's bytes."""

import numpy as np
from rclpy.serialization import serialize_message

from ..unit.test_msg_codec import (_assert_same_bytes, _encoder, _joint_state, _random_case,
                                   JOINT_STATE, ODOMETRY)


def test_dds_delivers_the_codecs_bytes(domain_id):
    """Over Fast DDS the codec's bytes are the message's bytes, both ways.

    A raw subscriber gets exactly the codec's bytes from an ordinary publisher (zero padding,
    no estimate slack), and an ordinary subscriber reads a publisher of the codec's bytes as
    the message.
    """
    import time

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    rng = np.random.default_rng(17)
    cases = []
    for type_name in (ODOMETRY, JOINT_STATE, 'geometry_msgs/msg/AccelStamped',
                      'rosgraph_msgs/msg/Clock'):
        stamp, strings, values, msg = _random_case(type_name, rng)
        if type_name == JOINT_STATE:                 # empty velocity and effort, as the sim
            values.update(velocity=np.zeros(0), effort=np.zeros(0))
            msg = _joint_state(stamp, strings, values)
        encoder = _encoder(type_name, strings, values)
        cases.append((type_name, msg, encoder, encoder.encode(stamp, *values.values())))
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        node = rclpy.create_node('codec_probe', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        raw, typed, publishers = {}, {}, []
        for k, (type_name, msg, _, data) in enumerate(cases):
            kind = type(msg)
            node.create_subscription(kind, f'typed_{k}', lambda d, k=k: raw.setdefault(k, d),
                                     10, raw=True)
            node.create_subscription(kind, f'bytes_{k}', lambda m, k=k: typed.setdefault(k, m),
                                     10)
            publishers.append((node.create_publisher(kind, f'typed_{k}', 10), msg))
            publishers.append((node.create_publisher(kind, f'bytes_{k}', 10), data))
        deadline = time.monotonic() + 30.0
        while (len(raw) < len(cases) or len(typed) < len(cases)) \
                and time.monotonic() < deadline:
            for publisher, payload in publishers:
                publisher.publish(payload)
            executor.spin_once(timeout_sec=0.05)
        for k, (type_name, msg, encoder, data) in enumerate(cases):
            assert raw.get(k) == data, type_name
            assert k in typed, type_name
            _assert_same_bytes(data, serialize_message(typed[k]), encoder)
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
