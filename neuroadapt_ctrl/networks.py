"""Per-channel linear-in-weights networks (paper section 2.3.1).

Channel ``i`` estimates ``dhat_i = W_i^T Phi_i(X, U, Us)``.  The weight
vectors of all channels travel as one flat vector ``W = [W_1; ...; W_n]``
(signals ``W[k]``), so that python-control can wire them by base name.
"""

import numpy as np
import control as ct

from . import _kernels
from ._kernels import read_only
from ._validation import _short, as_finite_array, positive_int
from .basis import KroneckerBasis, factor_tables

__all__ = ['ChannelNetworks']


class ChannelNetworks:
    """The networks of all state channels and the layout of their weights.

    Parameters
    ----------
    bases : list of KroneckerBasis or None
        One entry per state channel; ``None`` for a channel with no network
        (its estimate is zero).  A single basis is used for every channel.
    nstates : int, optional
        Number of channels, needed when `bases` is a single basis.

    Attributes
    ----------
    nstates : int
        Number of channels ``n``.
    nweights : int
        Length of the flat weight vector.
    depends_on_control : bool
        True when some channel's basis has control or slack factors.

    Examples
    --------
    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> basis = nac.KroneckerBasis(x={0: 'trig'})
    >>> nets = nac.ChannelNetworks([None, basis])
    >>> nets.nweights, nets.slices
    (3, [slice(0, 0, None), slice(0, 3, None)])
    >>> nets.output(np.array([1.0, 2.0, 3.0]), [0.0, 0.0])
    array([0., 4.])
    """

    def __init__(self, bases, nstates=None):
        if isinstance(bases, KroneckerBasis):
            if nstates is None:
                raise ct.ControlArgument(
                    "nstates: expected the number of channels when a single "
                    "basis is given")
            bases = [bases] * positive_int(nstates, 'nstates')
        try:
            bases = list(bases)
        except TypeError:
            raise ct.ControlArgument(
                f"bases: expected a list of KroneckerBasis or None, got "
                f"{bases!r}") from None
        for i, basis in enumerate(bases):
            if basis is not None and not isinstance(basis, KroneckerBasis):
                raise ct.ControlArgument(
                    f"bases[{i}]: expected a KroneckerBasis or None, got "
                    f"{basis!r}")
        if nstates is not None and len(bases) != nstates:
            raise ct.ControlDimension(
                f"bases: expected {nstates} entries (one per state), got "
                f"{len(bases)}")
        if not bases:
            raise ct.ControlArgument("bases: expected at least one channel")
        self.bases = bases
        self.nstates = len(bases)
        sizes = [0 if b is None else b.size for b in bases]
        edges = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        self.slices = [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]
        self.nweights = int(edges[-1])
        self.depends_on_control = any(
            b is not None and b.depends_on_control for b in bases)
        # kernel rows: the channels with a network, sorted so that channels
        # whose bases have equal control parts are adjacent (one Phi_v each)
        keys = {}
        active = [(keys.setdefault(b.control_key, len(keys)), i)
                  for i, b in enumerate(bases) if b is not None]
        self._rows = sorted(active)
        self._kernel_data = {}

    def kernel_data(self, ninputs):
        """``(layout, tables, objects)`` for the kernels, with control
        indices into ``V = [U; Us]`` for `ninputs` controls."""
        data = self._kernel_data.get(ninputs)
        if data is None:
            channel = np.array([i for _, i in self._rows], dtype=np.int64)
            layout = read_only((
                channel,
                np.array([self.slices[i].start for i in channel],
                         dtype=np.int64),
                np.array([g for g, _ in self._rows], dtype=np.int64)))
            tables, objects = factor_tables(
                [self.bases[i].rows(ninputs) for i in channel])
            data = self._kernel_data[ninputs] = (layout, tables, objects)
        return data

    def check_sizes(self, nstates, ninputs, nslack):
        """Raise if the channels or basis indices do not fit the system."""
        if self.nstates != nstates:
            raise ct.ControlDimension(
                f"networks: expected {nstates} channels (one per state), "
                f"got {self.nstates}")
        for i, basis in enumerate(self.bases):
            if basis is not None:
                basis.check_sizes(nstates, ninputs, nslack, name=f"bases[{i}]")

    def split(self, W):
        """Per-channel weight vectors (views) of a flat weight vector.

        `W` may carry trailing axes (a time history of shape
        ``(nweights, ntimes)``); each piece keeps them.
        """
        W = np.asarray(W)
        if W.dtype.kind not in 'biuf' or W.ndim == 0:
            raise ct.ControlArgument(
                f"W: expected a numeric array of {self.nweights} weights "
                f"along the first axis, got {_short(W)}")
        if W.shape[0] != self.nweights:
            raise ct.ControlDimension(
                f"W: expected {self.nweights} weights along the first axis, "
                f"got shape {W.shape}")
        return [W[s] for s in self.slices]

    def output(self, W, x, u=None, us=None):
        """Network outputs ``dhat_i = W_i^T Phi_i(X, U, Us)``, shape (n,)."""
        u = np.zeros(0) if u is None else as_finite_array(u, 'u').reshape(-1)
        us = np.zeros(0) if us is None else \
            as_finite_array(us, 'us').reshape(-1)
        for i, basis in enumerate(self.bases):
            if basis is not None:
                basis.check_sizes(self.nstates, u.size, us.size,
                                  name=f"bases[{i}] (u, us)")
        return self.output_folded(self.at_state(W, x),
                                  np.concatenate([u, us]), u.size)

    def _run(self, fun, ninputs, *args):
        layout, tables, objects = self.kernel_data(ninputs)
        kernels = _kernels.select(None, objects is not None, 'networks')
        return getattr(kernels, fun)(*args, layout, tables, objects)

    def at_state(self, W, x):
        """Fold the weights with the state features at a fixed state.

        Row ``r`` of the result (one per channel with a network, see
        `kernel_data`) is ``a_r = M_r^T Phi_x,r(X)`` with ``M_r`` the
        channel's weights reshaped to ``(state_size, control_size)``, so
        that ``dhat_i(V) = a_r . Phi_v(V)``: the work the control solver
        does once per solve instead of once per iteration.
        """
        x = as_finite_array(x, 'x')
        if x.shape != (self.nstates,):
            raise ct.ControlDimension(
                f"x: expected a state of {self.nstates} values, got shape "
                f"{x.shape}")
        W = as_finite_array(W, 'W')
        if W.shape != (self.nweights,):
            raise ct.ControlDimension(
                f"W: expected {self.nweights} weights, got shape {W.shape}")
        return self._run('fold', 0, x, W)

    def output_folded(self, folded, V, ninputs):
        """Network outputs from `at_state`, at the augmented control ``V``."""
        return self._run('network_output', ninputs,
                         np.asarray(V, dtype=float), folded, self.nstates)

    def jacobian_folded(self, folded, V, ninputs):
        """Derivative of `output_folded` with respect to ``V = [U; Us]``.

        Returns an ``(n, len(V))`` matrix; `folded` is from `at_state`.
        """
        return self._run('network_jacobian', ninputs,
                         np.asarray(V, dtype=float), folded, self.nstates)
