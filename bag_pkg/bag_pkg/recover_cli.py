"""
recover_bag DIR: finish a killed recording or repair a damaged one, so every tool can read it.

A thin command line over `bag_pkg.recovery.recover_bag`: a file cut by a kill is finished in
place; damage in the middle is skipped and the repaired file written beside the input, which
it replaces once it reads back whole (the original kept as NAME_0.mcap.damaged); metadata.yaml
is written. Damage it does not understand is refused with the file untouched. Errors give one
line on stderr and exit code 1; Ctrl-C exits with 130.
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
        description='Finish an unfinished rosbag2 MCAP bag (a killed recorder) or repair a '
                    'damaged one: keep every message that can be read, write the index, '
                    'summary and metadata.yaml, and report the messages kept and lost. Damage '
                    'in the middle is repaired into a new file that replaces the input only '
                    'when it reads back whole (the original is kept as .damaged). A finished '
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
