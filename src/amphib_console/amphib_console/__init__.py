"""amphib_console."""
