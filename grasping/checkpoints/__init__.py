"""Shipped BiGraspFormer weights (data only; see TRAINING.md)."""
