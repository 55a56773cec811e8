"""cell layer."""
