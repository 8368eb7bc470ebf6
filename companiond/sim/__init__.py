"""Simulator: scene, depth renderer, vehicle model, simulated autopilot, pilots, lockstep runner.

Uses only the core and the adapters' interfaces; plugs into the daemon at the adapters.
"""
