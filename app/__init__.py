"""GlassRecon application layer: CLI, FastAPI web app, viser 3D server.

Composes :mod:`glassrecon_core`; holds no numerical code of its own.
"""
