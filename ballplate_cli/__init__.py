"""ballplate: study runner for ball-and-plate trajectory-tracking control."""
__version__ = "0.1.0"
