"""Per-channel linear-in-weights networks (paper section 2.3.1).

Channel ``i`` estimates ``dhat_i = W_i^T Phi_i(X, U, Us)``.  The weight
vectors of all channels travel as one flat vector ``W = [W_1; ...; W_n]``
(signals ``W[k]``), so that python-control can wire them by base name.
"""

import numpy as np
import control as ct

from .basis import KroneckerBasis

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
    groups : list of (KroneckerBasis, ndarray, list of slice)
        Channels sharing one basis object: the basis, their indices and
        their weight slices (features are evaluated once per group).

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
            bases = [bases] * int(nstates)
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
        # The channels that have a network, with their weight slices
        self._active = [(i, b, self.slices[i]) for i, b in enumerate(bases)
                        if b is not None]
        # Channels sharing a basis share its feature evaluations
        groups = {}
        for i, b, s in self._active:
            groups.setdefault(id(b), (b, [], []))
            groups[id(b)][1].append(i)
            groups[id(b)][2].append(s)
        self.groups = [(b, np.array(idx), sl) for b, idx, sl in groups.values()]
        # Channels whose bases have equal control parts share Phi_v(V)
        control = {}
        for i, b, _ in self._active:
            control.setdefault(b.control_key, (b, []))[1].append(i)
        self._control_groups = [(b, np.array(idx)) for b, idx in control.values()]

    def check_sizes(self, nstates, ninputs, nslack):
        """Raise if the channels or basis indices do not fit the system."""
        if self.nstates != nstates:
            raise ct.ControlDimension(
                f"networks: expected {nstates} channels (one per state), "
                f"got {self.nstates}")
        for i, basis, _ in self._active:
            basis.check_sizes(nstates, ninputs, nslack, name=f"bases[{i}]")

    def split(self, W):
        """Per-channel weight vectors (views) of a flat weight vector.

        `W` may carry trailing axes (a time history of shape
        ``(nweights, ntimes)``); each piece keeps them.
        """
        W = np.asarray(W)
        if W.shape[0] != self.nweights:
            raise ct.ControlDimension(
                f"W: expected {self.nweights} weights along the first axis, "
                f"got shape {W.shape}")
        return [W[s] for s in self.slices]

    def output(self, W, x, u=None, us=None):
        """Network outputs ``dhat_i = W_i^T Phi_i(X, U, Us)``, shape (n,)."""
        dhat = np.zeros(self.nstates)
        for basis, idx, slices in self.groups:
            phi = basis(x, u, us)
            for i, s in zip(idx, slices):
                dhat[i] = W[s] @ phi
        return dhat

    def at_state(self, W, x):
        """Fold the weights with the state features at a fixed state.

        Returns, per group of channels whose bases have the same control
        part, the rows ``a_i = M_i^T Phi_x,i(X)`` with ``M_i`` the weights
        of channel ``i`` reshaped to ``(state_size, control_size)``, so that
        ``dhat_i(V) = a_i . Phi_v(V)``: the work the control solver does
        once per solve instead of once per iteration.
        """
        rows = {}
        for basis, idx, slices in self.groups:
            phi_x = basis.state_features(x)
            for i, s in zip(idx, slices):
                rows[i] = phi_x @ W[s].reshape(basis.state_size,
                                               basis.control_size)
        return [(basis, idx, np.array([rows[i] for i in idx]))
                for basis, idx in self._control_groups]

    def output_folded(self, folded, V, ninputs):
        """Network outputs from `at_state`, at the augmented control ``V``."""
        dhat = np.zeros(self.nstates)
        for basis, idx, rows in folded:
            dhat[idx] = rows @ basis.control_features_at(V, ninputs) \
                if basis.depends_on_control else rows[:, 0]
        return dhat

    def jacobian_folded(self, folded, V, ninputs):
        """Derivative of `output_folded` with respect to ``V = [U; Us]``.

        Returns an ``(n, len(V))`` matrix; `folded` is from `at_state`.
        """
        jac = np.zeros((self.nstates, len(V)))
        for basis, idx, rows in folded:
            if basis.depends_on_control:
                jac[idx] = rows @ basis.control_jacobian_at(V, ninputs)
        return jac
