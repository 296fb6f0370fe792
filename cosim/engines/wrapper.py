"""The base of engines that wrap another (:class:`cosim.engines.recorder.DeckRecorder`,
:class:`cosim.engines.conditions.AtConditions`): they change what is run or keep what ran, and
leave the wrapped engine's life to whoever made it."""

from __future__ import annotations


class WrappedEngine:
    """``inner``'s name and attributes; ``close()`` and ``with`` do not close ``inner``."""

    def __init__(self, inner):
        self.inner = inner
        self.name = inner.name

    def __getattr__(self, name):  # summary(), decks, replacements, ... of the wrapped engine
        if name == "inner":  # not set yet (copy, unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.inner, name)

    def close(self) -> None:  # the inner engine belongs to whoever made it
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
