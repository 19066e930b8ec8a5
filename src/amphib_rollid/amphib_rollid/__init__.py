"""amphib_rollid."""
