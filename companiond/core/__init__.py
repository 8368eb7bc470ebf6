"""Pure core: geometry, perception, control. No I/O, no asyncio, no clock reads."""
