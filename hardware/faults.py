"""The one exception the real cell raises when it stops: a named fault with a clear message.

``kind`` is the short name written to the session log as ``fault:<kind>`` (``link_lost``,
``stale_data``, ``protective_stop``, ``emergency_stop``, ``program_not_running``,
``over_force``, ``cell_timeout``, ``cell_rate``, ``cell_stale``; from the cell process
``parent_died``, ``terminated`` and, raised in the parent, ``cell_process_died``; ...).
"""


class FaultError(RuntimeError):
    """The arm was stopped (or stopped itself) for ``kind``; the message says why."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(f"hardware fault {kind}: {message}")
        self.kind = kind
        self.detail = message

    def __reduce__(self):
        """Pickles as ``FaultError(kind, message)``: the cell process sends faults to the parent."""
        return FaultError, (self.kind, self.detail)
