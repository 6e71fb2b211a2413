"""Signal gathers: ``y -> M y`` for a connection matrix ``M``, as a slice
copy, an index take, zeros or a sparse product (the cheapest that is
exact).  The fused evaluation calls them; the compiled loop reads their
indices to write its own wiring."""

import numpy as np
import scipy.sparse


def gather(matrix):
    """A function ``y -> matrix @ y``, an index gather when it can be."""
    dense = np.asarray(matrix)
    rows, cols = np.nonzero(dense)
    if np.array_equal(rows, np.arange(dense.shape[0])) and \
            np.all(dense[rows, cols] == 1):
        if cols.size and np.array_equal(cols, np.arange(cols[0],
                                                        cols[0] + cols.size)):
            # a contiguous block: a slice copy is cheaper than a gather
            return _Slice(int(cols[0]), int(cols[0] + cols.size))
        return _Take(cols)
    if not rows.size:
        return _Zeros(np.zeros(dense.shape[0]))
    return _Product(scipy.sparse.csr_array(dense))


class _Slice:
    """``y -> y[first:last].copy()``."""

    def __init__(self, first, last):
        self.first, self.last = first, last

    def __call__(self, y):
        return y[self.first:self.last].copy()


class _Take:
    """``y -> y[cols]``."""

    def __init__(self, cols):
        self.cols = cols

    def __call__(self, y):
        return y[self.cols]


class _Zeros:
    """``y -> zeros`` (the same array every call)."""

    def __init__(self, zeros):
        self.zeros = zeros

    def __call__(self, y):
        return self.zeros


class _Product:
    """``y -> sparse @ y``."""

    def __init__(self, sparse):
        self.sparse = sparse

    def __call__(self, y):
        return self.sparse @ y
