"""``TaskError``, in a module that imports nothing of hybridgen: the task parser
(derive/task.py) and the preconditions of the derivations (derive/schemes) both raise it, and
neither has to import the other for it."""


class TaskError(ValueError):
    """A task file (or command line) that cannot be used; the message names the file and the
    field."""


__all__ = ["TaskError"]
