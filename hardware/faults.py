"""The one exception the real cell raises when it stops: a named fault with a clear message.

``kind`` is the short name written to the session log as ``fault:<kind>`` (``link_lost``,
``stale_data``, ``protective_stop``, ``emergency_stop``, ``program_not_running``,
``over_force``, ``cell_timeout``, ``cell_rate``, ...).
"""


class FaultError(RuntimeError):
    """The arm was stopped (or stopped itself) for ``kind``; the message says why."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(f"hardware fault {kind}: {message}")
        self.kind = kind
        self.detail = message
