"""The MuJoCo sandwich kitchen."""
