"""The nfslam presets (`*.yaml`), installed as the package `nfslam.configs`.

This file makes the folder a regular package: setuptools' editable install maps `nfslam.configs` onto this
folder only for a package with an `__init__.py`, and `importlib.resources` finds the presets through it.
"""
