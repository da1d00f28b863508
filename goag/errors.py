"""The error types goag raises for bad input; each message says what was wrong and what is expected."""


class GoagError(ValueError):
    """Base class of every input error raised by goag."""


class GripperError(GoagError):
    """A gripper folder, config or URDF that cannot be used."""


class TaxonomyError(GoagError):
    """A taxonomy file with problems; the message lists every one with its location."""
