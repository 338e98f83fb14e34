# The paper's own published numbers, as printed (a preset: scored beside the identity default
# and the fitted chain; they were fitted on the paper's Gazebo scene, not on this one).
# Read by tracker_node (calibration_file) like any calibration file, and by the scorer's
# paper-preset row, which also applies the truth's conversions of eq. 20-24 below.
format: tracker_calibration/1
paper:
  cm_per_px: 0.0245                    # eq. 5-6
  x_coeffs: [-0.0403, 0.7938, -0.0036] # eq. 7: -0.0036 S^2 + 0.7938 S - 0.0403 (cm)
  y_coeffs: [-0.4439, 0.0395, -0.0068] # eq. 8: -0.0068 S^2 + 0.0395 S - 0.4439 (cm)
truth_rotation:
  coeffs: [20.89, 2.8828, 0.0812]      # eq. 24: 0.0812 R^2 + 2.8828 R + 20.89 (deg)
paper_truth:
  # eq. 20-21 as printed: p (cm) = (offset - p (m)) / 100
  offsets_m: [0.099, 0.043]
  scale: 0.01
  # eq. 22-23: R_GP = atan2(R32, R33) in degrees (1-based rotation-matrix indices)
  rotation_elements: [[3, 2], [3, 3]]
