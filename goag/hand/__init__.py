"""The hand: gripper model, grasp taxonomy, workspace basis and the aligned-distance fields on it."""
