"""The bring-up's exception."""


class BringupError(RuntimeError):
    """The graph cannot be started or did not come up (the message says which node, why)."""
