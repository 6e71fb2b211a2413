"""Signal labels, python-control style."""

__all__ = []


def labels(prefix, size):
    """Signal labels ``prefix[0] ... prefix[size-1]``."""
    return [f"{prefix}[{i}]" for i in range(size)]
