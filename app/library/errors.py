"""The library's refusals, which the API turns into status codes.

They live apart from `app.library.demos` so that its helpers (`app.library.tags`,
`app.library.demo_store`) raise them without importing the library; callers import them
from `app.library.demos`, as before.
"""


class NotFoundError(LookupError):
    """No such demo (or dataset): the API answers 404."""


class ConflictError(RuntimeError):
    """The request conflicts with the library's state: the API answers 409."""
