"""``python -m anat_control.configuration``: the parameter docs table, or a file check.

* ``--markdown``: print ``docs/parameters.md`` (every parameter of every node);
* ``--check FILE...``: check parameter files against the definitions, as ROS 2 applies
  them (``/**`` wildcards, namespaced node names): every problem of every file, each naming
  the file, node and parameter, with the closest known name for a misspelt one (exit 1).
"""
from __future__ import annotations

import argparse
import sys

from .docs import markdown
from .files import ParameterFileError, check_parameter_file


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='python -m anat_control.configuration',
                                     description=__doc__.splitlines()[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument('--markdown', action='store_true',
                       help='print the parameter reference (docs/parameters.md)')
    group.add_argument('--check', nargs='+', metavar='FILE', help='check parameter files')
    args = parser.parse_args(argv)
    if args.markdown:
        sys.stdout.write(markdown())
        return 0
    failed = False
    for path in args.check:
        try:
            check_parameter_file(path)
        except ParameterFileError as error:
            for problem in error.problems:
                print(f'error: {problem}', file=sys.stderr)
            failed = True
            continue
        print(f'{path}: ok')
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
