"""labrig: bench software for the friction-inertial rotary piezo motor."""

__version__ = "0.1.0"
