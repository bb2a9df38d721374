"""ACT-LoRA LeRobot policy plugin."""
