"""The experiments: one module per reproduction or benchmark, importable from an installed wheel.

``scripts/<name>.py`` in a source checkout is a one-line shim that runs the module of the same name.
"""
