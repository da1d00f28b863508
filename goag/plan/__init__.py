"""Planning: objects, palm poses, force closure, the grasp optimiser and the planner pipeline."""
