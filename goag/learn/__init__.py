"""Training: sample generation from the gripper alone, the training loops and the one-command recipe."""
