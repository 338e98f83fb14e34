"""
The floor of the retrack_bag figure: read and parse every image of a bag, without tracking.

A module of its own with only what the floor needs, because the floor is timed as a whole
process beside retrack_bag: importing the rest of the tracker benchmark (the simulator, ROS
messages) would add about 0.4 s to a run of well under a second.
"""
from pathlib import Path
import sys
import time

from bag_pkg.reader import BagReader
from common_pkg.contract import IMAGE_TOPIC
from tracker_pkg.cdr_messages import parse_image_cdr
from tracker_pkg.image_conversion import image_to_rgb


def read_images_only(bag: Path) -> int:
    """Read and parse every image of a bag without tracking; return how many."""
    n = 0
    with BagReader(bag) as reader:
        for msg in reader.messages([IMAGE_TOPIC]):
            img = parse_image_cdr(msg.data)
            image_to_rgb(img.height, img.width, img.encoding, img.step, img.data)
            n += 1
    return n


if __name__ == '__main__':
    # python -m bench_pkg.retrack_floor BAG: prints 'frames seconds' (seconds in process).
    start = time.perf_counter()
    count = read_images_only(Path(sys.argv[1]))
    print(count, time.perf_counter() - start)
