# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Every parameter a real node declares is in its schema, with the schema's descriptor.

Each node class is built in-process on its own rclpy context (not spun): what it
declared is compared with :func:`parameter_schema.declared` for its timing.
"""

from dot_assign_ros.core.kinds import Timing
from dot_assign_ros.ros import parameter_schema as schema
import pytest

#: What rclpy declares on every node.
RCLPY_OWN = {'use_sim_time', 'start_type_description_service'}


def _nodes(name, timing, tmp_path):
    """The node(s) ``name`` of ``timing``, built as their executables build them."""
    from rclpy.parameter import Parameter
    overrides = [Parameter('timing', value=str(timing)), Parameter('agents', value=2)]
    if name == 'sim':
        from dot_assign_ros.sim_node import SimNode
        return SimNode, dict(parameter_overrides=overrides)
    if name == 'assignment':
        from dot_assign_ros.nodes.assignment_node import AssignmentNode
        return AssignmentNode, dict(parameter_overrides=overrides)
    if name == 'controller':
        from dot_assign_ros.nodes.controller_node import ControllerNode
        return ControllerNode, dict(parameter_overrides=overrides, namespace='/agent_0')
    if name == 'markers':
        from dot_assign_ros.nodes.markers_node import MarkersNode
        return MarkersNode, dict(parameter_overrides=overrides[1:])
    from dot_assign_ros.nodes.recorder_node import RecorderNode
    return RecorderNode, dict(bag=tmp_path / 'bag', parameter_overrides=overrides[1:])


CASES = [('sim', Timing.LOCKSTEP), ('sim', Timing.LIVE), ('assignment', Timing.LOCKSTEP),
         ('assignment', Timing.LIVE), ('controller', Timing.LOCKSTEP),
         ('controller', Timing.LIVE), ('markers', None), ('recorder', None)]


@pytest.mark.parametrize('name,timing', CASES, ids=[f'{n}-{t}' for n, t in CASES])
def test_a_node_declares_exactly_its_schema(tmp_path, domain_id, name, timing):
    import rclpy
    from rcl_interfaces.msg import ParameterType
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = None
    try:
        cls, kwargs = _nodes(name, timing, tmp_path)
        node = cls(context=context, **kwargs)
        entries = schema.declared(schema.NODES[name][1], timing)
        declared = dict(node.get_parameters_by_prefix(''))
        assert set(declared) - RCLPY_OWN == {p.name for p in entries}
        types = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
                 float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING,
                 list: ParameterType.PARAMETER_STRING_ARRAY}
        for p in entries:
            descriptor = node.describe_parameter(p.name)
            assert descriptor.description == p.description, p.name
            assert descriptor.additional_constraints == p.constraints, p.name
            assert descriptor.read_only == (not p.run_time), p.name
            assert descriptor.type == types[type(p.default)], p.name
            if p.name not in ('timing', 'agents'):
                assert declared[p.name].value == p.default, p.name
    finally:
        if node is not None:
            if name == 'recorder':
                node.close()
            node.destroy_node()
        context.try_shutdown()
