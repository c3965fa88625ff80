"""The one error a bag import raises: a ``ValueError`` whose message is one line."""


class BagError(ValueError):
    """A bag or topics file that cannot be turned into a Dataset; the message names the topic
    or key at fault."""
