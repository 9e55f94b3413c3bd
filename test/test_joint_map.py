"""Joints are mapped by name, whatever order and extra joints a driver publishes."""
import array
import math

import numpy as np
import pytest

from anat_control.control.joint_map import JointMap, JointStateError

pytestmark = pytest.mark.unit

JOINTS = ('joint1', 'joint2', 'joint3')


def test_other_order_and_extra_joints_map_by_name():
    names = ['gripper', 'joint3', 'joint1', 'wheel', 'joint2']
    position = array.array('d', [9.0, 0.3, 0.1, 8.0, 0.2])
    velocity = array.array('d', [9.0, -3.0, -1.0, 8.0, -2.0])
    q, dq = JointMap(JOINTS).extract(names, position, velocity)
    np.testing.assert_array_equal(q, [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(dq, [-1.0, -2.0, -3.0])


def test_plain_lists_work_too():
    q, _ = JointMap(JOINTS).extract(list(JOINTS), [1.0, 2.0, 3.0], [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(q, [1.0, 2.0, 3.0])


@pytest.mark.parametrize('names,position,velocity,reason', [
    (['joint1', 'joint2'], [0.0, 0.0], [0.0, 0.0], r"\['joint3'\] missing"),
    (['joint1', 'joint2', 'joint3', 'joint1'], [0.0] * 4, [0.0] * 4, 'duplicate'),
    (list(JOINTS), [0.0, 0.0], [0.0, 0.0, 0.0], '3 names but 2 positions'),
    (list(JOINTS), [0.0] * 3, [], 'both are required'),
    (list(JOINTS), [0.0, math.nan, 0.0], [0.0] * 3, r"non-finite .* \['joint2'\]"),
    (list(JOINTS), [0.0] * 3, [0.0, 0.0, math.inf], r"non-finite .* \['joint3'\]"),
])
def test_unusable_states_are_refused_with_a_reason(names, position, velocity, reason):
    with pytest.raises(JointStateError, match=reason):
        JointMap(JOINTS).extract(names, position, velocity)


def test_a_nan_in_an_uncontrolled_joint_is_ignored():
    q, _ = JointMap(JOINTS).extract(['joint1', 'joint2', 'joint3', 'gripper'],
                                    [0.1, 0.2, 0.3, math.nan], [0.0, 0.0, 0.0, math.nan])
    np.testing.assert_array_equal(q, [0.1, 0.2, 0.3])


@pytest.mark.parametrize('joints', [(), ('a', 'a'), ('a', '')])
def test_bad_joint_lists_are_refused(joints):
    with pytest.raises(ValueError, match='joints'):
        JointMap(joints)
