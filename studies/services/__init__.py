"""Writes: every change to the study data goes through a function here.

Views, forms, admin actions and Celery tasks call these and hold no rules.
"""


class ServiceError(Exception):
    """A request the rules refuse; ``status`` is the HTTP status an API answers with."""

    def __init__(self, message: str, *, status: int = 400, code: str = "invalid") -> None:
        super().__init__(message)
        self.message = message
        self.status = status
        self.code = code
