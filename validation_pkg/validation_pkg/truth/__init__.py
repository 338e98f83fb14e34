"""Ground truth: the Pinocchio model of the arms and the kinematics node."""
