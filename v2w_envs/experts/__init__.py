"""Scripted experts that read privileged simulator state (``bind(env)``), one module per benchmark.

Modules are imported on demand; this package imports nothing heavy.
"""
