"""Process plumbing shared by the package's ROS 2 nodes: init, spin, clean shutdown.

Every node's ``main`` is one line::

    def main(args=None):
        return run(MyNode, args)

    if __name__ == '__main__':
        sys.exit(main())

:func:`run` initialises rclpy, builds the node, spins it until SIGINT/SIGTERM (or
``rclpy.shutdown()``, or the node setting its ``done`` attribute), then calls the node's
optional ``close()`` hook (flush files, log totals), destroys the node and shuts rclpy down.
The hook also runs when a callback raised, so files get closed in every case but SIGKILL. After
a signal the rclpy context is already shut down when ``close()`` runs: it can write files and
log, but not publish (and the node's own logger adds a "Failed to publish log message to
rosout" line; a child logger such as ``rclpy.logging.get_logger('plant.close')`` does not).

The executor is rclpy's EventsExecutor (about half the latency and CPU of the
SingleThreadedExecutor on these machines), driven by ``spin_once`` in a loop that checks
``rclpy.ok()``: its ``spin()`` never returns after SIGINT here (shared/ros/NOTES.md).
``ANAT_EXECUTOR=single`` selects the SingleThreadedExecutor instead.

Why not ``rclpy.spin(node)``: with the rclpy signal handlers, SIGINT and SIGTERM end
``spin`` with ``rclpy.executors.ExternalShutdownException``, not ``KeyboardInterrupt``
(see /work/shared/ros/NOTES.md); both must be caught for a zero exit status.

A node constructor that finds its parameters unusable raises a ``ValueError``, best
:class:`ConfigurationError` or ``nodes.params.ParameterError``: :func:`run` prints the message
without a traceback (only where it was raised) and returns exit status 2.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
import contextlib
import os
import sys
import traceback

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

EXIT_OK = 0
EXIT_BAD_CONFIGURATION = 2


def _executor():
    if os.environ.get('ANAT_EXECUTOR', 'events') == 'single':
        return SingleThreadedExecutor()
    from rclpy.experimental import EventsExecutor

    return EventsExecutor()


class ConfigurationError(ValueError):
    """A node cannot start with the parameters it was given (message says which and why)."""


def run(node_factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Run one node in this process until SIGINT/SIGTERM; return the exit status.

    Parameters
    ----------
    node_factory : callable
        Builds the node, e.g. the node class. Called after ``rclpy.init``, so parameters
        given as ``--ros-args -p name:=value`` reach it.
    args : sequence of str, optional
        Command line for ``rclpy.init`` (default: ``sys.argv``).

    Returns
    -------
    int
        0 after a signal or ``rclpy.shutdown()``, 2 if the factory raised a ``ValueError``
        (bad parameters). Other exceptions propagate after cleanup.
    """
    rclpy.init(args=args)
    node = None
    executor = None
    try:
        try:
            node = node_factory()
        except ValueError as exc:  # bad parameters: the message is for the user
            print(f'error: {exc}', file=sys.stderr, flush=True)
            if not isinstance(exc, ConfigurationError):
                where = traceback.extract_tb(exc.__traceback__)[-1]
                print(f'  ({type(exc).__name__} raised at {where.filename}:{where.lineno})',
                      file=sys.stderr, flush=True)
            return EXIT_BAD_CONFIGURATION
        executor = _executor()
        executor.add_node(node)
        # SIGINT/SIGTERM: the normal way to stop a node.
        with contextlib.suppress(KeyboardInterrupt, ExternalShutdownException):
            while rclpy.ok() and not getattr(node, 'done', False):
                executor.spin_once(timeout_sec=0.1)
        return EXIT_OK
    finally:
        try:
            close = getattr(node, 'close', None)
            if callable(close):
                close()
        finally:
            if executor is not None:
                executor.shutdown()
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()


__all__ = ['ConfigurationError', 'EXIT_BAD_CONFIGURATION', 'EXIT_OK', 'run']
