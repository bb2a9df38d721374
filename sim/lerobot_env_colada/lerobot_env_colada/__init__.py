"""LeRobot env plugin for the colada kitchen."""
