"""The daemon: the sans-I/O Controller, the service clock and the asyncio service."""
