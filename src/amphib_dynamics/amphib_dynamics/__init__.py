"""amphib_dynamics."""
