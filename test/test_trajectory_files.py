"""Waypoint files (reference.trajectory.files): CSV and YAML."""

import numpy as np
import pytest
from support.trajectory_helpers import T0, S

from anat_control.reference.trajectory import (
    Outcome,
    TrajectoryFollower,
    TrajectoryPoint,
    TrajectorySettings,
    load_waypoints,
    parse_waypoints_csv,
    parse_waypoints_yaml,
)

pytestmark = pytest.mark.unit

# --- waypoint files -------------------------------------------------------------------------
CSV = """# a comment, then the header
time_from_start, shoulder, elbow, shoulder/velocity, elbow/velocity
1.0, 0.5, -0.2, 0.1, 0.0

3.0, 0.0, 0.4, 0.0, 0.0
"""

YAML = """
joint_names: [shoulder, elbow]
points:
  - {time_from_start: 1.0, positions: [0.5, -0.2], velocities: [0.1, 0.0]}
  - {time_from_start: 3.0, positions: [0.0, 0.4], velocities: [0.0, 0.0]}
"""


def test_csv_and_yaml_give_the_same_goal(tmp_path):
    from_csv, from_yaml = parse_waypoints_csv(CSV), parse_waypoints_yaml(YAML)
    assert from_csv == from_yaml
    assert from_csv.joint_names == ('shoulder', 'elbow') and from_csv.start_time_ns == 0
    assert from_csv.points[0] == TrajectoryPoint(1.0, (0.5, -0.2), (0.1, 0.0))
    assert from_csv.points[1].accelerations is None
    (tmp_path / 'w.csv').write_text(CSV)
    (tmp_path / 'w.yml').write_text(YAML)
    assert load_waypoints(tmp_path / 'w.csv') == load_waypoints(tmp_path / 'w.yml') == from_csv
    follower = TrajectoryFollower(TrajectorySettings(('elbow', 'shoulder')))
    follower.hold([0.0, 0.0], T0)
    assert follower.submit(from_csv, T0).outcome is Outcome.ACCEPTED
    np.testing.assert_allclose(follower.update(T0 + 3 * S, [0.0, 0.0]).q_d, [0.4, 0.0])


def test_positions_only_csv():
    goal = parse_waypoints_csv('time_from_start,a\n0.5,1\n1.5,2\n')
    assert goal.points == (TrajectoryPoint(0.5, (1.0,)), TrajectoryPoint(1.5, (2.0,)))


@pytest.mark.parametrize('text,message', [
    ('a,b\n1,2\n', "no 'time_from_start' column"),
    ('time_from_start,a,b,a/velocity\n1,2,3,4\n', 'velocity columns for some joints only'),
    ('time_from_start,a,b/velocity\n1,2,3\n', "joint(s) ['b'] that have no position column"),
    ('time_from_start,a\n1,2\n2,x\n', "line 3, column 'a': 'x' is not a number"),
    ('time_from_start,a\n1,2,3\n', 'line 2: 3 values for 2 columns'),
    ('time_from_start,a\n2,0\n1,0\n', 'strictly increase'),
    ('time_from_start,a,a\n1,2,3\n', 'distinct'),
    ('', 'no header'),
])
def test_bad_csv_is_refused_with_where(text, message):
    with pytest.raises(ValueError) as error:
        parse_waypoints_csv(text, 'moves.csv')
    assert message in str(error.value) and 'moves.csv' in str(error.value)


@pytest.mark.parametrize('text,message', [
    ('joint_names: [a]\n', 'exactly joint_names and points'),
    ('joint_names: [a]\npoints: [{positions: [1]}]\n', 'point 0 must be a mapping'),
    ('joint_names: [a]\npoints: [{time_from_start: 1, positions: [1], speed: [0]}]\n',
     'point 0 must be a mapping'),
    ('joint_names: [a]\npoints: [{time_from_start: 1, positions: [1, 2]}]\n',
     '2 positions for 1 joint'),
    ('joint_names: [a]\npoints: [{time_from_start: 1, positions: [x]}]\n', 'list of numbers'),
    ('joint_names: [a\n', 'not valid YAML'),
])
def test_bad_yaml_is_refused_with_where(text, message):
    with pytest.raises(ValueError) as error:
        parse_waypoints_yaml(text, 'moves.yaml')
    assert message in str(error.value) and 'moves.yaml' in str(error.value)


def test_other_files_are_refused(tmp_path):
    with pytest.raises(ValueError, match='.csv, .yaml or .yml'):
        load_waypoints(tmp_path / 'moves.txt')
