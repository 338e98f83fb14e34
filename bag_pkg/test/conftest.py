"""Make the shared helpers of bag_pkg's tests (bag_test_data.py) importable."""
from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parent))
