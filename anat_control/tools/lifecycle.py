"""lifecycle: take a managed node (the controller) through its lifecycle states.

For users without ros2cli (``ros2 lifecycle set /anat_controller activate`` does the same on
a full ROS install)::

    python -m anat_control.lifecycle get                   # the controller's state
    python -m anat_control.lifecycle configure activate    # in order; stops at a failure
    python -m anat_control.lifecycle deactivate --node /anat_controller

It calls the node's standard services ``<node>/get_state`` and ``<node>/change_state``
(lifecycle_msgs), as ros2cli and ros2_control's spawner do. Transitions: configure, activate,
deactivate, cleanup, shutdown.

Exit status: 0 every transition succeeded; 1 one was refused (the node's log says why: e.g. a
parameter configure refused); 2 bad arguments; 3 no node, or no answer in time.

The ROS side is :mod:`anat_control.nodes.lifecycle_client`, whose
:class:`~anat_control.nodes.lifecycle_client.LifecycleClient` bringup uses on its own node.
"""
from __future__ import annotations

import sys

from ..nodes.lifecycle_client import (
    DEFAULT_NODE,
    EXIT_BAD_ARGUMENTS,
    EXIT_OK,
    TRANSITIONS,
    run_transitions,
)
from .cli import ToolParser, positive_float


def main(argv=None) -> int:
    parser = ToolParser('lifecycle', __doc__)
    parser.add_argument('transitions', nargs='+', metavar='TRANSITION',
                        choices=(*TRANSITIONS, 'get'),
                        help=f"'get' or transitions to take in order: {', '.join(TRANSITIONS)}")
    parser.add_argument('--node', default=DEFAULT_NODE,
                        help='the managed node')
    parser.add_argument('--timeout', type=positive_float, default=10.0,
                        help='seconds to wait for the node and each answer')
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:
        return EXIT_OK if exit_.code == 0 else EXIT_BAD_ARGUMENTS
    return run_transitions(args.node, args.transitions, args.timeout)


if __name__ == '__main__':
    sys.exit(main())
