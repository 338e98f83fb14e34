"""Calibration of the paper's chain: the least-squares fits and calibrate_tracker."""
