"""The data companiond ships: SITL scenarios and scenes, sample logs, the example configs.

``sitl_fixtures`` and ``config`` here are symlinks to the repository's top-level folders of the
same names (one copy in git); a wheel or an sdist holds the files themselves. Read them through
:mod:`companiond.resources`, never by a path relative to the source tree.
"""
