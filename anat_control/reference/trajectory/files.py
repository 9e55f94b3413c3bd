"""Waypoint files: CSV and YAML text read into a goal.

Waypoint files (:func:`load_waypoints`) for the client:

CSV: a header row naming the columns, one row per point. ``time_from_start`` (seconds) and
one column per joint, named after the joint, for the positions (rad); optional
``<joint>/velocity`` (rad/s) and ``<joint>/acceleration`` (rad/s²) columns, for every joint or
none. Blank lines and lines starting with ``#`` are skipped. For example::

    time_from_start, shoulder, elbow, shoulder/velocity, elbow/velocity
    1.0,             0.5,      -0.2,  0.0,               0.0
    3.0,             0.0,       0.4,  0.0,               0.0

YAML: the message's own layout, with ``time_from_start`` in seconds::

    joint_names: [shoulder, elbow]
    points:
      - {time_from_start: 1.0, positions: [0.5, -0.2], velocities: [0.0, 0.0]}
      - {time_from_start: 3.0, positions: [0.0, 0.4], velocities: [0.0, 0.0]}
"""
from __future__ import annotations

import csv
import io
import math
from pathlib import Path

from .goal import TrajectoryGoal, TrajectoryPoint, TrajectoryRefused, check_goal

VELOCITY_SUFFIX = '/velocity'
ACCELERATION_SUFFIX = '/acceleration'
TIME_COLUMN = 'time_from_start'


def _number(text: str, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f'{where}: {text!r} is not a number') from None
    if not math.isfinite(value):
        raise ValueError(f'{where}: {text!r} is not finite')
    return value


def parse_waypoints_csv(text: str, source: str = 'CSV') -> TrajectoryGoal:
    """Waypoints from CSV text (format in the module docstring); starts when it arrives."""
    rows = [(number, row) for number, row in enumerate(csv.reader(io.StringIO(text)), 1)
            if row and any(c.strip() for c in row) and not row[0].lstrip().startswith('#')]
    if not rows:
        raise ValueError(f'{source}: no header row')
    header_line, header = rows[0]
    columns = [c.strip() for c in header]
    if len(set(columns)) != len(columns) or not all(columns):
        raise ValueError(f'{source} line {header_line}: column names must be distinct and '
                         f'non-empty, got {columns}')
    if TIME_COLUMN not in columns:
        raise ValueError(f'{source} line {header_line}: no {TIME_COLUMN!r} column in {columns}')
    names = [c for c in columns if c != TIME_COLUMN and not c.endswith(
        (VELOCITY_SUFFIX, ACCELERATION_SUFFIX))]
    if not names:
        raise ValueError(f'{source} line {header_line}: no joint (position) columns')
    derived = {}
    for suffix in (VELOCITY_SUFFIX, ACCELERATION_SUFFIX):
        given = [c[:-len(suffix)] for c in columns if c.endswith(suffix)]
        strays = [g for g in given if g not in names]
        if strays:
            raise ValueError(f'{source} line {header_line}: {suffix[1:]} column(s) for joint(s) '
                             f'{strays} that have no position column')
        if given and len(given) != len(names):
            raise ValueError(f'{source} line {header_line}: {suffix[1:]} columns for some joints '
                             f'only ({given}); give them for every joint {names} or none')
        derived[suffix] = bool(given)
    where = {c: i for i, c in enumerate(columns)}
    points = []
    for line, row in rows[1:]:
        if len(row) != len(columns):
            raise ValueError(f'{source} line {line}: {len(row)} values for {len(columns)} '
                             'columns')

        def values(suffix, row=row, line=line):
            return tuple(_number(row[where[n + suffix]], f'{source} line {line}, column '
                                 f'{n + suffix!r}') for n in names)

        points.append(TrajectoryPoint(
            _number(row[where[TIME_COLUMN]], f'{source} line {line}, column {TIME_COLUMN!r}'),
            values(''), values(VELOCITY_SUFFIX) if derived[VELOCITY_SUFFIX] else None,
            values(ACCELERATION_SUFFIX) if derived[ACCELERATION_SUFFIX] else None))
    return _checked(TrajectoryGoal(tuple(names), points), source)


def parse_waypoints_yaml(text: str, source: str = 'YAML') -> TrajectoryGoal:
    """Waypoints from YAML text (format in the module docstring); starts when it arrives."""
    import yaml

    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ValueError(f'{source}: not valid YAML: {error}') from None
    if not isinstance(data, dict) or set(data) != {'joint_names', 'points'}:
        raise ValueError(f'{source}: expected a mapping with exactly joint_names and points, got '
                         f'{sorted(data) if isinstance(data, dict) else type(data).__name__}')
    names, raw_points = data['joint_names'], data['points']
    if not isinstance(names, list) or not isinstance(raw_points, list):
        raise ValueError(f'{source}: joint_names and points must be lists')
    keys = {'time_from_start', 'positions', 'velocities', 'accelerations'}
    points = []
    for k, raw in enumerate(raw_points):
        if not isinstance(raw, dict) or not {'time_from_start', 'positions'} <= set(raw) <= keys:
            raise ValueError(f'{source}: point {k} must be a mapping with time_from_start, '
                             f'positions and optionally velocities, accelerations; got {raw!r}')
        try:
            points.append(TrajectoryPoint(raw['time_from_start'], raw['positions'],
                                          raw.get('velocities'), raw.get('accelerations')))
        except TrajectoryRefused as error:
            raise ValueError(f'{source}: point {k}: {error}') from None
    return _checked(TrajectoryGoal(tuple(str(n) for n in names), points), source)


def _checked(goal: TrajectoryGoal, source: str) -> TrajectoryGoal:
    try:
        check_goal(goal)
    except TrajectoryRefused as error:
        raise TrajectoryRefused(f'{source}: {error}') from None
    return goal


def load_waypoints(path) -> TrajectoryGoal:
    """Waypoints from a ``.csv`` or ``.yaml`` / ``.yml`` file (formats in the module docstring).

    Raises
    ------
    ValueError
        For another suffix or a malformed file; the message names the file and the line.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == '.csv':
        return parse_waypoints_csv(path.read_text(), str(path))
    if suffix in ('.yaml', '.yml'):
        return parse_waypoints_yaml(path.read_text(), str(path))
    raise ValueError(f'{path}: waypoint files are .csv, .yaml or .yml')
