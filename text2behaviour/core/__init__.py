"""Shared, model-agnostic code: features, audio I/O, artifacts, config, training loop, errors.

`core` imports only third-party libraries, never a sibling package.
"""
