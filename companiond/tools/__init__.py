"""Offline analysis tools (post-flight review, sensor coverage) built on core and adapters."""
