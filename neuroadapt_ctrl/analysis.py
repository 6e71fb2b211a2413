"""Reading results: signals by name, weight histories, error measures, figures."""

import functools
import re

import numpy as np
import control as ct

from ._validation import _short, as_finite_array, positive_float

__all__ = ['signal', 'signals', 'weight_history', 'weight_norms',
           'approximation_error', 'learning_target', 'rms', 'save_figures']


def _response(resp, name='resp'):
    """Check that `resp` is a simulation result (not its outputs array)."""
    if not isinstance(resp, ct.TimeResponseData):
        hint = " (pass the response itself, not resp.outputs)" \
            if isinstance(resp, np.ndarray) else ""
        raise ct.ControlArgument(
            f"{name}: expected a TimeResponseData (the result of "
            f"ct.input_output_response){hint}, got {_short(resp)}")
    return resp


def _label(value, name):
    if not isinstance(value, str) or not value:
        raise ct.ControlArgument(
            f"{name}: expected a signal name (a non-empty str), got "
            f"{_short(value)}")
    return value


def _loop(loop):
    """Check that `loop` is an AdaptiveLoop (what weight readers need)."""
    if not all(hasattr(loop, attr) for attr in
               ('adaptive_law', 'networks', 'split', 'plant')):
        raise ct.ControlArgument(
            f"loop: expected the AdaptiveLoop that was simulated (from "
            f"create_adaptive_loop), got {_short(loop)}")
    return loop


def _params(resp, params):
    """`params` checked, or by default those `resp` was simulated with."""
    _response(resp)
    if params is None:
        return dict(getattr(resp, 'params', None) or {})
    if not isinstance(params, dict):
        raise ct.ControlArgument(
            f"params: expected a dict of parameters or None, got "
            f"{_short(params)}")
    return params


def _rows(resp):
    """``(labels, arrays)``: the response's outputs, states and inputs as
    plain arrays, a row per signal (None where absent), and their labels
    (empty where absent).

    The arrays python-control keeps (``y``, ``x``, ``u``), not its
    ``outputs`` properties: those are time-major with ``transpose=True``
    and squeezed for one signal, and a NamedSignal parses every index.
    """
    labels, arrays = [], []
    for names, data in ((resp.output_labels, resp.y),
                        (resp.state_labels, resp.x),
                        (resp.input_labels, resp.u)):
        present = bool(names) and data is not None
        labels.append(tuple(names) if present else ())
        arrays.append(np.atleast_2d(np.asarray(data)) if present else None)
    return labels, arrays


@functools.lru_cache(maxsize=32)
def _positions(outputs, states, inputs):
    """``({label: (part, row)}, {base: {i: (part, row)}})``: where each
    label is, and each ``base[i]``, the first of each in the order outputs,
    states, inputs.  Parsed once per set of labels (a sweep's runs share
    theirs), not scanned per call: a loop has hundreds of weight labels."""
    by_label, by_base = {}, {}
    for part, labels in enumerate((outputs, states, inputs)):
        for k, label in enumerate(labels):
            by_label.setdefault(label, (part, k))
            match = _NUMBERED.match(label)
            if match:
                by_base.setdefault(match.group(1), {}).setdefault(
                    int(match.group(2)), (part, k))
    return by_label, by_base


_NUMBERED = re.compile(r"(.*)\[(\d+)\]$")


def signal(resp, name):
    """The history of one signal of a `TimeResponseData`, by label.

    Outputs are searched first, then states (``'sysname_label'`` in an
    interconnected system), then inputs.

    Parameters
    ----------
    resp : TimeResponseData
        A simulation result.
    name : str
        The signal's label, for example ``'x[0]'``.

    Returns
    -------
    ndarray, shape (ntimes,)

    Examples
    --------
    >>> import numpy as np
    >>> import control as ct
    >>> import neuroadapt_ctrl as nac
    >>> sys = ct.nlsys(lambda t, x, u, p: -x, None, states=['x[0]'],
    ...                outputs=['y'], inputs=0)
    >>> resp = ct.input_output_response(sys, [0, 1], 0, [1.0])
    >>> nac.signal(resp, 'y').round(2)
    array([1.  , 0.37])
    """
    _response(resp)
    _label(name, 'name')
    labels, arrays = _rows(resp)
    found = _positions(*labels)[0].get(name)
    if found is not None:
        return arrays[found[0]][found[1]]
    raise ct.ControlArgument(
        f"name: no signal {name!r} in the response; outputs are "
        f"{list(resp.output_labels)}")


def _signals_of(resp, base, what):
    """`signals` for a helper that needs them: a response without them is
    the wrong response (named ``resp``), not a wrong base name."""
    try:
        return signals(resp, base)
    except ct.ControlArgument as exc:
        if not str(exc).startswith('base: no signals'):
            raise
        outputs = str(list(resp.output_labels))
        if len(outputs) > 120:
            outputs = outputs[:117] + "..."
        raise ct.ControlArgument(
            f"resp: no signals {base}[i] in the response, which {what} "
            f"needs; expected a simulation of an adaptive loop (outputs "
            f"are {outputs})") from None


def signals(resp, base):
    """All signals ``base[0], base[1], ...`` stacked.

    Parameters
    ----------
    resp : TimeResponseData
        A simulation result.
    base : str
        The base name, for example ``'x'`` for ``x[0], x[1], ...``.

    Returns
    -------
    ndarray, shape (count, ntimes)

    Examples
    --------
    >>> import control as ct
    >>> import neuroadapt_ctrl as nac
    >>> sys = ct.nlsys(lambda t, x, u, p: -x, None, states=2, inputs=0)
    >>> resp = ct.input_output_response(sys, [0, 1], 0, [1.0, 2.0])
    >>> nac.signals(resp, 'x').shape
    (2, 2)
    """
    _response(resp)
    _label(base, 'base')
    if re.search(r"\[\d+\]$", base):
        raise ct.ControlArgument(
            f"base: expected a base name such as 'x' (for x[0], x[1], ...), "
            f"got {base!r}; use signal(resp, {base!r}) for one signal")
    labels, arrays = _rows(resp)
    found = {i: arrays[part][k] for i, (part, k)
             in _positions(*labels)[1].get(base, {}).items()}
    if not found:
        raise ct.ControlArgument(
            f"base: no signals {base!r}[i] in the response; outputs are "
            f"{list(resp.output_labels)}")
    if sorted(found) != list(range(len(found))):
        raise ct.ControlArgument(
            f"base: signals {base!r}[i] are not numbered 0..{len(found) - 1}")
    return np.array([found[i] for i in range(len(found))])


def weight_history(resp, loop):
    """Per-channel weight histories of a simulated `AdaptiveLoop`.

    Parameters
    ----------
    resp : TimeResponseData
        A simulation of ``loop.sys``.
    loop : AdaptiveLoop
        The loop that was simulated.

    Returns
    -------
    list of ndarray or None
        Entry ``i`` has shape ``(p_i, ntimes)``; None for a channel with no
        network.

    Examples
    --------
    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import van_der_pol
    >>> ex = van_der_pol.paper_example(tfinal=1.0, npoints=11)
    >>> resp = ex.adaptive.simulate(ex.timepts)
    >>> [w.shape for w in nac.weight_history(resp, ex.loop)]
    [(27, 11), (27, 11)]
    """
    _response(resp)
    _loop(loop)
    prefix = f"{loop.adaptive_law.name}_W"
    if not any(label.startswith(prefix + '[')
               for label in resp.state_labels or ()):
        raise ct.ControlArgument(
            f"resp: no weight states {prefix}[k] in the response; expected "
            f"a simulation of loop.sys (with return_states)")
    W = signals(resp, prefix)
    if W.shape[0] != loop.networks.nweights:
        raise ct.ControlArgument(
            f"loop: its networks have {loop.networks.nweights} weights, the "
            f"response {W.shape[0]} weight states {prefix}[k]; expected the "
            f"loop that was simulated")
    return [None if basis is None else piece
            for basis, piece in zip(loop.networks.bases,
                                    loop.networks.split(W))]


def weight_norms(resp, loop):
    """Norm of each channel's weights over time, ``||W_i(t)||``.

    Parameters
    ----------
    resp : TimeResponseData
        A simulation of ``loop.sys``.
    loop : AdaptiveLoop
        The loop that was simulated.

    Returns
    -------
    ndarray, shape (nstates, ntimes)
        Zero rows for channels with no network.

    Examples
    --------
    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import van_der_pol
    >>> ex = van_der_pol.paper_example(tfinal=1.0, npoints=11)
    >>> norms = nac.weight_norms(ex.adaptive.simulate(ex.timepts), ex.loop)
    >>> norms.shape, float(norms[0, 0])
    ((2, 11), 0.0)
    """
    history = weight_history(resp, loop)      # checks resp and loop
    return np.array([np.zeros(resp.time.size) if w is None else
                     np.linalg.norm(w, axis=0) for w in history])


def approximation_error(resp):
    """The networks' training error ``e_a = X - Xa`` over time.

    Parameters
    ----------
    resp : TimeResponseData
        A simulation of an adaptive loop (outputs ``x[i]`` and ``xa[i]``).

    Returns
    -------
    ndarray, shape (nstates, ntimes)

    Examples
    --------
    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import van_der_pol
    >>> ex = van_der_pol.paper_example(tfinal=1.0, npoints=11)
    >>> ea = nac.approximation_error(ex.adaptive.simulate(ex.timepts))
    >>> bool(np.all(ea[:, 0] == 0))         # Xa(0) = X(0)
    True
    """
    x, xa = (_signals_of(resp, base, 'approximation_error')
             for base in ('x', 'xa'))
    if x.shape != xa.shape:
        raise ct.ControlDimension(
            f"resp: expected as many xa[i] as x[i] signals, got "
            f"{len(xa)} and {len(x)}")
    return x - xa


def learning_target(resp, loop, params=None):
    """What the networks should learn, along a simulated `AdaptiveLoop`.

    Channel ``i`` learns whatever the approximate system's known part
    misses of the plant: ``f(X, U) + d(X) - f0(X) - g0(X) U - C(X) Us``
    (without ``- r(X, U)`` when the loop keeps the known residual).  That
    is the true uncertainty plus the non-affine remainder minus the slack
    term; comparing the network outputs with ``d(X)`` alone is wrong
    wherever a slack or remainder is present.

    Parameters
    ----------
    resp : TimeResponseData
        A simulation of ``loop.sys``.
    loop : AdaptiveLoop
        The loop that was simulated.
    params : dict, optional
        The parameters of the simulation; default those the response
        records (``resp.params``).

    Returns
    -------
    ndarray, shape (nstates, ntimes)
        Compare row ``i`` with ``signal(resp, f'dhat[{i}]')``.

    Examples
    --------
    In the Van der Pol example ``C = [-10, 10]``, so the targets of the
    two channels add up to ``d2(X) = -cos x2``:

    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import van_der_pol
    >>> ex = van_der_pol.paper_example(tfinal=1.0, npoints=11)
    >>> resp = ex.adaptive.simulate(ex.timepts)
    >>> target = nac.learning_target(resp, ex.loop)
    >>> x2 = nac.signal(resp, 'x[1]')
    >>> bool(np.allclose(target.sum(axis=0), -np.cos(x2)))
    True
    """
    _loop(loop)
    params = _params(resp, params)
    x, u = (_signals_of(resp, base, 'learning_target')
            for base in ('x', 'u'))
    if x.shape[0] != loop.split.nstates:
        raise ct.ControlDimension(
            f"resp: expected {loop.split.nstates} signals x[i] (the loop's "
            f"states), got {x.shape[0]}")
    split = loop.split
    us = _signals_of(resp, 'us', 'learning_target') if split.nslack else np.zeros((0, x.shape[1]))
    target = np.empty_like(x)
    plant_params = {**loop.plant.params, **params}
    for k, t in enumerate(resp.time):
        actual = np.asarray(loop.plant.updfcn(t, x[:, k], u[:, k], plant_params),
                            dtype=float)
        if loop.keep_residual:
            known = split.f(t, x[:, k], u[:, k], params)
        else:
            known = split.f0(t, x[:, k], params) + \
                split.g0(t, x[:, k], params) @ u[:, k]
        if split.nslack:
            known = known + split.slack(t, x[:, k], params) @ us[:, k]
        target[:, k] = actual - known
    return target


def rms(values, axis=-1):
    """Root mean square along `axis`.

    Parameters
    ----------
    values : array_like
        The values.
    axis : int
        Axis to average over (the time axis of ``signals``, by default).

    Returns
    -------
    ndarray or float

    Examples
    --------
    >>> import neuroadapt_ctrl as nac
    >>> float(nac.rms([3.0, -3.0]))
    3.0
    """
    values = as_finite_array(values, 'values')
    if values.size == 0:
        raise ct.ControlArgument(
            f"values: expected at least one value, got an empty array of "
            f"shape {values.shape}")
    if axis is not None:
        if isinstance(axis, (bool, np.bool_)) or \
                not isinstance(axis, (int, np.integer)) or \
                not -max(values.ndim, 1) <= axis < max(values.ndim, 1):
            raise ct.ControlArgument(
                f"axis: expected an integer axis of an array with "
                f"{values.ndim} dimension(s), or None, got {_short(axis)}")
        if values.ndim == 0:
            axis = None
        elif values.shape[axis] == 0:
            raise ct.ControlArgument(
                f"values: expected at least one value along axis {axis}, "
                f"got shape {values.shape}")
    return np.sqrt(np.mean(values ** 2, axis=axis))


def save_figures(figures, outdir, dpi=120):
    """Save matplotlib figures as ``outdir/<name>.png`` and close them.

    Parameters
    ----------
    figures : dict of str to matplotlib.figure.Figure
        Figures by file name (without extension).
    outdir : str or path
        Folder, created if missing.
    dpi : int
        Resolution.

    Returns
    -------
    list of pathlib.Path
        The files written.

    Examples
    --------
    >>> import tempfile
    >>> import matplotlib.pyplot as plt
    >>> import neuroadapt_ctrl as nac
    >>> fig, ax = plt.subplots()
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     [path.name for path in nac.save_figures({'demo': fig}, folder)]
    ['demo.png']
    """
    import pathlib
    import matplotlib.pyplot as plt

    if not isinstance(figures, dict):
        raise ct.ControlArgument(
            f"figures: expected a dict of file name to Figure, got "
            f"{_short(figures)}")
    for name, fig in figures.items():
        if not isinstance(name, str) or not name or '/' in name \
                or '\\' in name:
            raise ct.ControlArgument(
                f"figures: expected file names without folders, got "
                f"{name!r}")
        if not hasattr(fig, 'savefig'):
            raise ct.ControlArgument(
                f"figures[{name!r}]: expected a matplotlib Figure, got "
                f"{_short(fig)}")
    dpi = positive_float(dpi, 'dpi')
    try:
        outdir = pathlib.Path(outdir)
    except TypeError:
        raise ct.ControlArgument(
            f"outdir: expected a folder path, got {_short(outdir)}") from None
    outdir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in figures.items():
        paths.append(outdir / f'{name}.png')
        fig.savefig(paths[-1], dpi=dpi)
        plt.close(fig)
    return paths
