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


def test_the_sims_command_intake_reads_commands_over_dds(domain_id):
    """CommandChannel (the sim's intake) gets a plain publisher's and ours alike, over Fast DDS.

    For each command type the sim takes: random inputs sent as rclpy messages and as
    :class:`CommandPublisher` bytes reach :meth:`CommandChannel.subscribe` as CDR bytes with a
    publisher GID, and :meth:`CommandChannel.to_command` gives what ``msg_to_command`` gives
    the message sent, bit for bit, and its stamp.
    """
    import time

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from dot_assign_ros import msg_conversions as conv
    from dot_assign_ros.core.models import get_model
    from dot_assign_ros.ros import topics
    from dot_assign_ros.ros.channels import CommandChannel, CommandPublisher
    from dot_assign_ros.ros.publisher_identity import destroy_attributed
    rng = np.random.default_rng(24)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        node = rclpy.create_node('command_probe', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        heard, cases = {}, []
        for k, model_name in enumerate(('double_integrator', 'quadcopter')):
            model = get_model(model_name)
            channel = CommandChannel(model, 'agent_0')
            for source in ('plain', 'codec'):
                topic = f'/{source}_{k}/agent_0/cmd'
                channel.subscribe(node, topic, lambda data, gid, key=(source, k), c=channel:
                                  heard.setdefault(key, []).append((c.to_command(data), gid)),
                                  topics.CMD.profile)
            plain = node.create_publisher(channel.msg_type, f'/plain_{k}/agent_0/cmd',
                                          topics.CMD.profile)
            ours = CommandPublisher(node, model, f'/codec_{k}/agent_0/cmd', topics.CMD.profile,
                                    agent='agent_0')
            sent = [(rng.uniform(-20, 20, model.input_dim), 0.02 * j) for j in range(5)]
            cases.append((k, model, channel, plain, ours, sent))
        # Publish until each intake has heard every command (a reader may match its writer
        # after the writer matched it), then compare what came with what went.
        deadline = time.monotonic() + 30.0

        def done():
            return len(heard) == 2 * len(cases) and all(
                len({stamp for (_, stamp), _ in h}) == 5 for h in heard.values())
        while time.monotonic() < deadline and not done():
            for k, model, channel, plain, ours, sent in cases:
                for u, t in sent:
                    plain.publish(conv.command_to_msg(u, model, t, channel.frame))
                    ours.publish(u, t, channel.frame)
            executor.spin_once(timeout_sec=0.05)
            for _ in range(40):
                executor.spin_once(timeout_sec=0.0)
        assert done(), {key: len(h) for key, h in heard.items()}
        for k, model, channel, _, _, sent in cases:
            by_stamp = {conv.stamp_parts(t): u for u, t in sent}
            for source in ('plain', 'codec'):
                for (u, stamp), gid in heard[(source, k)]:
                    u_sent = by_stamp[tuple(stamp)]
                    msg = conv.command_to_msg(u_sent, model, conv.stamp_to_seconds(stamp),
                                              channel.frame)
                    assert u.tobytes() == conv.msg_to_command(msg, model).tobytes()
                    assert u.tobytes() == np.asarray(u_sent, float).tobytes()
                    assert len(gid) == 16 and any(gid)
        executor.shutdown()
        destroy_attributed(node)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
