"""Driving a follow-up stage in the tests."""

from __future__ import annotations


def drive(stage, f, limit=10_000):
    """Run a stage to its stop, telling ``f`` at each asked point; return the number of asks."""
    asks = 0
    while not stage.stop() and asks < limit:
        cs = stage.ask()
        if not cs:
            break
        asks += 1
        stage.tell(cs, [float(f(c.x)) for c in cs])
    return asks
