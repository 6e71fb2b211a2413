"""The paper's example systems, each with a ``paper_example()``."""

from ._cases import Case, PaperExample

__all__ = ['Case', 'PaperExample']
