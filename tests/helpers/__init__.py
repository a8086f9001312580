"""Helpers for the adapter tests: a fake ask/tell optimizer and a fake external solver."""
