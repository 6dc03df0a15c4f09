"""The simulated world: objects, MuJoCo cell, simulated Kinects, grasp trials, data generation."""
