"""sorter_gui: operator application for a vision-guided robotic sorting cell."""

__version__ = "0.1.0"
