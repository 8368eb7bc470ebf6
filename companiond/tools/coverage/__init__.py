"""The paper's sensor-coverage analysis (Section IV.A) as a tool: footprints, metrics, bounds.

Modules: :mod:`.footprint` (pure geometry), :mod:`.rigs`, :mod:`.analysis` (grid and the
protection-zone rule), :mod:`.report` (PNG, HTML, text), :mod:`.empirical` (rendered scenes through
the flight detector). The CLI is ``companiond coverage`` (docs/coverage.md).
"""
