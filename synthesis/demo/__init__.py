"""Internals of the procedural demo actor; the public API is :mod:`synthesis.demo_actor`."""
