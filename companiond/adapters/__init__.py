"""Adapters between the pure core and the world: MAVLink link, camera sources, logs, systemd."""
