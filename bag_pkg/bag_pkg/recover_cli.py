"""
recover_bag DIR: finish the bag of a recorder that was killed, so every tool can read it.

A thin command line over `bag_pkg.recovery.recover_bag`: the unfinished .mcap is repaired in
place (every complete chunk kept, index and summary written) and metadata.yaml is written.
Errors give one line on stderr and exit code 1; Ctrl-C exits with 130.
"""
import argparse
import sys
from typing import List, Optional

from bag_pkg.recovery import recover_bag
from common_pkg.cli import run_cli


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of recover_bag."""
    parser = argparse.ArgumentParser(
        prog='recover_bag',
        description='Finish an unfinished rosbag2 MCAP bag (a killed recorder): keep every '
                    'complete chunk, write the index, summary and metadata.yaml. A finished '
                    'bag is left as it is.')
    parser.add_argument('bag', help='the bag directory (or its .mcap file)')
    parser.add_argument('-q', '--quiet', action='store_true', help='print nothing on success')
    return parser


def _run(args: argparse.Namespace) -> int:
    report = recover_bag(args.bag)
    if not args.quiet:
        for line in report.lines():
            print(line)
    return 0


def main(argv: Optional[List[str]] = None) -> int:
    """Run recover_bag; return the exit code (0 done, 1 error, 130 interrupted)."""
    return run_cli(build_parser(), _run, argv, distribution='bag_pkg')


if __name__ == '__main__':
    sys.exit(main())
