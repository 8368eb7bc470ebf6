"""companiond: a MAVLink companion daemon for assisted close-range power-pole inspection."""

__version__ = "0.1.0"
