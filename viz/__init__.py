"""Rerun logging and blueprints for episodes, rollouts and learning sessions."""
