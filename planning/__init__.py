"""Inverse kinematics, collision checking, motion planning and timing for the two arms."""
