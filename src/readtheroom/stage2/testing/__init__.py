"""Fakes shipped for tests and demos (clearly named as such)."""
