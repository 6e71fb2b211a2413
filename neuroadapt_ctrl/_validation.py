"""Argument checks shared by the public factories.

Every error names the argument, quotes the value and says what was expected,
and uses python-control's exception types so callers can catch them alike.
"""

import inspect
import math
import operator

import numpy as np
import control as ct

__all__ = []


def state_names(indices):
    """``x[0], x[2]`` for the state indices [0, 2]."""
    return ", ".join(f"x[{i}]" for i in indices)


def _short(value, limit=120):
    """A one-line rendering of `value` for error messages; never raises.

    Arrays, lists and tuples of numbers are summarised by numpy; anything
    else (strings, whose numpy rendering drops the commas; ragged nesting;
    objects without a usable repr) falls back to a truncated ``repr`` or,
    failing that, to its type.
    """
    try:
        if isinstance(value, (np.ndarray, list, tuple)):
            try:
                array = np.asarray(value)
                if array.dtype.kind not in 'biufc':
                    raise TypeError
                text = np.array2string(array, threshold=8, precision=4)
            except Exception:       # not numbers, or ragged
                text = repr(value)
        else:
            text = repr(value)
    except Exception:               # a repr that raises
        text = f"<{type(value).__name__} object>"
    text = " ".join(text.split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _nested_shape(value):
    """Shape of nested lists/tuples/arrays, or None where it is ragged."""
    if isinstance(value, np.ndarray):
        return value.shape
    if not isinstance(value, (list, tuple)):
        return ()
    shapes = [_nested_shape(item) for item in value]
    if any(shape is None for shape in shapes) or len(set(shapes)) > 1:
        return None
    return (len(value),) + (shapes[0] if shapes else ())


def as_finite_array(value, name, shape=None):
    """Convert to a float array, check it is finite and, if given, its shape.

    Text, complex numbers, None and ragged nesting are rejected (never
    silently converted: ``'1.5'`` or ``1 + 2j`` would be a guess).
    """
    if _nested_shape(value) is None:
        raise ct.ControlArgument(
            f"{name}: expected a numeric array of consistent shape, got "
            f"{_short(value)}")
    try:
        raw = np.asarray(value)
    except Exception:
        raise ct.ControlArgument(
            f"{name}: expected a numeric array, got {_short(value)}") from None
    if raw.dtype.kind == 'c':
        raise ct.ControlArgument(
            f"{name}: expected real values, got {_short(value)}")
    if raw.dtype.kind not in 'iufO' or (
            raw.dtype.kind == 'O' and any(
                item is None or isinstance(item, (str, bytes, complex, bool,
                                                  np.bool_))
                for item in raw.flat)):
        # True is not a number here: K=True would read as a gain of 1
        raise ct.ControlArgument(
            f"{name}: expected a numeric array, got {_short(value)}")
    try:
        arr = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        raise ct.ControlArgument(
            f"{name}: expected a numeric array, got {_short(value)}") from None
    if shape is not None and arr.shape != tuple(shape):
        raise ct.ControlDimension(
            f"{name}: expected shape {tuple(shape)}, got shape {arr.shape} "
            f"({_short(value)})")
    if not np.all(np.isfinite(arr)):
        raise ct.ControlArgument(
            f"{name}: expected finite values, got {_short(value)}")
    return arr


def initial_state(value, name, sys):
    """An initial state for `sys`: finite, exactly ``sys.nstates`` values.

    `ct.input_output_response` pads a short initial state with zeros (and
    warns only when its last value is nonzero); the library's entry points
    refuse it, naming the argument and the system's state count.
    """
    arr = as_finite_array(value, name)
    if arr.ndim != 1 or arr.size != sys.nstates:
        raise ct.ControlDimension(
            f"{name}: expected {sys.nstates} initial states (one per state "
            f"of {sys.name!r}), got shape {arr.shape} ({_short(value)}); "
            f"python-control would pad a short one with zeros")
    return arr


def finite_float(value, name):
    """Check a real, finite scalar (a physical parameter, an initial value)."""
    arr = as_finite_array(value, name)
    if arr.ndim != 0:
        raise ct.ControlDimension(
            f"{name}: expected a scalar, got shape {arr.shape} "
            f"({_short(value)})")
    return float(arr)


def flag(value, name):
    """Check a boolean option (True or False, not any truthy object)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ct.ControlArgument(
            f"{name}: expected True or False, got {_short(value)}")
    return bool(value)


#: The parameters the adaptive blocks read from ``params``
NAC_PARAMS = ('nac_K', 'nac_tol', 'nac_maxiter', 'nac_gamma', 'nac_sigma')


def check_nac_params(params, prefix='nac_', known=NAC_PARAMS,
                     what='adaptive'):
    """A ``nac_*`` (or other `prefix`) key that no block reads is a typo."""
    unknown = [key for key in params if isinstance(key, str)
               and key.startswith(prefix) and key not in known]
    if unknown:
        raise ct.ControlArgument(
            f"params: unknown {what} parameter {unknown[0]!r}; expected "
            f"some of {list(known)}")


def block_params(block):
    """The parameters a block of a loop keys ``'<its name>.<param>'`` (a
    user block, see ``_user_blocks._UserFunction``), without the prefix."""
    prefix = f"{block.name}."
    return sorted(key[len(prefix):] for key in block.params
                  if isinstance(key, str) and key.startswith(prefix))


def check_block_params(params, blocks):
    """A ``'<block>.<param>'`` key of `params` must name one of `blocks`
    (a loop's) and, for a block that keys its parameters so, one of them:
    anything else is a typo that would change nothing."""
    named = {block.name: block for block in blocks}
    for key in params:
        if not (isinstance(key, str) and '.' in key):
            continue
        name, param = key.split('.', 1)
        if name not in named:
            raise ct.ControlArgument(
                f"params: {key!r} names no block of the loop: {name!r} is "
                f"not one of {sorted(named)} (a block's parameters are keyed "
                f"'<block name>.<parameter>')")
        own = block_params(named[name])
        if own and param not in own:
            raise ct.ControlArgument(
                f"params: {key!r} is no parameter of {name}; it declares "
                f"{own}")
        if not own:
            reads = f"unprefixed: {param!r}" if param.startswith('nac_') \
                else "as python-control gives it: a key reaches it unprefixed"
            raise ct.ControlArgument(
                f"params: {key!r}: {name} declares no parameters of its "
                f"own, so no key '{name}.<parameter>' reaches it; it reads "
                f"the params dict {reads}")


def check_flat_params(params, blocks, dotted, readers):
    """An unprefixed key of `params` (a loop's) that changes nothing: a
    dict per block (``{'plant': {'m': 2}}``, python-control hands it on
    as one value), or, where nothing in the loop reads unprefixed keys
    (`readers` empty: every user block declares its params), a key that is
    neither ``nac_*`` nor a block's own."""
    named = {block.name: block for block in blocks}
    for key, value in params.items():
        if not isinstance(key, str) or '.' in key or key.startswith('nac_') \
                or key in dotted:
            continue
        if key in named and isinstance(value, dict):
            own = block_params(named[key])
            hint = (f"{key} declares {own}, keyed '{key}.<parameter>': "
                    f"params={{{', '.join(repr(f'{key}.{p}') + ': ...' for p in own[:2])}}}"
                    if own else f"{key} declares no parameters of its own "
                    f"and sees the params dict unprefixed: params="
                    f"{{{', '.join(f'{p!r}: ...' for p in list(value)[:2])}}}")
            raise ct.ControlArgument(
                f"params: {key!r} is a dict {_short(value)}, which reaches "
                f"no block: python-control hands params on flat, so a "
                f"block's parameters are not nested under its name; {hint}")
        if readers is not None and not readers:
            keyed = sorted(k for ks in dotted.values() for k in ks)
            raise ct.ControlArgument(
                f"params: {key!r} reaches no block of the loop: every user "
                f"block declares its parameters, keyed '<block name>."
                f"<parameter>' ({keyed}), and the adaptive blocks read "
                f"{list(NAC_PARAMS)}")


def known_keys(options, name, known, what='option'):
    """Check an options dict: a dict whose keys are all in `known`.

    Unknown keys raise `ct.ControlArgument` (a TypeError, like an unknown
    keyword argument) naming the key and listing the known ones.
    """
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise ct.ControlArgument(
            f"{name}: expected a dict of options, got {_short(options)}")
    unknown = [key for key in options if key not in known]
    if unknown:
        raise ct.ControlArgument(
            f"{name}: unknown {what} {unknown[0]!r}; expected some of "
            f"{sorted(known)}")
    return dict(options)


def per_channel(value, name, size, *, positive=False, nonnegative=False,
                infinite=False):
    """Broadcast a scalar or length-`size` vector of per-channel values.

    With `infinite`, ``+inf`` entries are allowed ("none", for a bound).
    """
    if isinstance(value, (bool, np.bool_)):
        raise ct.ControlArgument(
            f"{name}: expected a number or one per channel, got {value!r}")
    unbounded = False
    if infinite and _nested_shape(value) is not None:
        try:
            raw = np.asarray(value, dtype=float)
        except (TypeError, ValueError):     # text: as_finite_array says so
            raw = None
        if raw is not None:
            unbounded = raw == np.inf
            value = np.where(unbounded, 1.0, raw)
    arr = as_finite_array(value, name)
    if arr.ndim == 0:
        arr = np.full(size, float(arr))
    if np.any(unbounded):
        arr = np.where(np.broadcast_to(unbounded, arr.shape), np.inf, arr)
    if arr.shape != (size,):
        raise ct.ControlDimension(
            f"{name}: expected a scalar or a vector of length {size}, got "
            f"shape {arr.shape} ({_short(value)})")
    if positive and np.any(arr <= 0):
        raise ct.ControlArgument(
            f"{name}: expected positive values, got {_short(value)}")
    if nonnegative and np.any(arr < 0):
        raise ct.ControlArgument(
            f"{name}: expected non-negative values, got {_short(value)}")
    return arr


def gain_matrix(value, name, size, semidefinite=False):
    """A positive definite gain: scalar, diagonal vector or full matrix
    (positive semidefinite and symmetric with `semidefinite`, as an LQR
    state weight)."""
    arr = as_finite_array(value, name)
    if arr.ndim < 2:
        arr = np.diag(per_channel(arr, name, size))
    if arr.shape != (size, size):
        raise ct.ControlDimension(
            f"{name}: expected a scalar, a vector of length {size} or a "
            f"{size}x{size} matrix, got shape {arr.shape}")
    lowest = np.min(np.linalg.eigvalsh((arr + arr.T) / 2))
    if semidefinite:
        scale = max(1.0, float(np.max(np.abs(arr))))
        if not np.allclose(arr, arr.T, rtol=0, atol=1e-12 * scale) \
                or lowest < -1e-12 * scale:
            raise ct.ControlArgument(
                f"{name}: expected a symmetric positive semidefinite "
                f"matrix, got {_short(value)}")
    elif lowest <= 0:
        raise ct.ControlArgument(
            f"{name}: expected a positive definite matrix, got {_short(value)}")
    return arr


def positive_int(value, name):
    """Check an iteration count or size (a Python or numpy integer >= 1).

    Floats (even ``3.0``), text and booleans are rejected: a count given
    as ``1.5`` or ``'10'`` is a mistake to report, not to round.
    """
    if isinstance(value, (bool, np.bool_)):
        index = None
    else:
        try:
            index = operator.index(value)   # int, np.integer, 0-d int array
        except TypeError:
            index = None
    if index is None or index < 1:
        raise ct.ControlArgument(
            f"{name}: expected a positive integer, got {_short(value)}")
    return int(index)


def nonnegative_int(value, name):
    """Check a size that may be zero (a count of slack controls)."""
    if isinstance(value, (int, np.integer)) and not isinstance(
            value, (bool, np.bool_)) and value == 0:
        return 0
    try:
        return positive_int(value, name)
    except ct.ControlArgument:
        raise ct.ControlArgument(
            f"{name}: expected a non-negative integer, got "
            f"{_short(value)}") from None


def system_name(value, name='name'):
    """A system name: None (python-control numbers it) or a non-empty str
    without a dot (python-control refuses one, and the loop's params are
    keyed ``'<block name>.<param>'``)."""
    if value is not None and (not isinstance(value, str) or not value
                              or '.' in value):
        raise ct.ControlArgument(
            f"{name}: expected a system name (a non-empty str without '.') "
            f"or None, got {_short(value)}")
    return value


def model_with_states(sys, name):
    """A model (``X' = f(X, U)``) has states: a static system there is most
    likely a controller (an LQR gain), read as a model of no states."""
    if isinstance(sys, ct.InputOutputSystem) and sys.nstates == 0:
        kind = 'StateSpace' if isinstance(sys, ct.StateSpace) else 'system'
        raise ct.ControlArgument(
            f"{name}: expected a model with states, X' = f(X, U), got "
            f"{sys.name!r}, a static {kind} with no states (inputs "
            f"{_short(list(sys.input_labels))}, outputs "
            f"{_short(list(sys.output_labels))}): a controller where the "
            f"model belongs?")
    return sys


def instance_of(value, cls, name, what=None):
    """Check ``isinstance(value, cls)``, naming the argument."""
    if not isinstance(value, cls):
        article = 'an ' if cls.__name__[0] in 'AEIOU' else 'a '
        raise ct.ControlArgument(
            f"{name}: expected {what or article + cls.__name__}, got "
            f"{_short(value)}")
    return value


def callable_of(fun, name, signature):
    """Check a user callback: callable and able to take the arguments of
    `signature` (a text such as ``'f0(t, x, params)'``), checked once by
    binding, so that a callback of the wrong arity is named here rather
    than failing at its first call deep in a solve."""
    if not callable(fun):
        raise ct.ControlArgument(
            f"{name}: expected a callable {signature}, got {_short(fun)}")
    nargs = signature.count(',') + 1 if '(' in signature and \
        signature.split('(', 1)[1].strip(') ') else 0
    try:
        inspect.signature(fun).bind(*([None] * nargs))
    except TypeError:
        count = {1: 'one', 2: 'two', 3: 'three', 4: 'four'}.get(nargs, nargs)
        raise ct.ControlArgument(
            f"{name}: expected a callable {signature} of {count} arguments, "
            f"got {_short(fun)}, which cannot take them") from None
    except ValueError:              # no signature (a builtin): not checked
        pass
    return fun


def figure_size(value, name='figsize'):
    """None or a (width, height) pair of positive inches, for matplotlib."""
    if value is None:
        return None
    arr = as_finite_array(value, name)
    if arr.shape != (2,) or np.any(arr <= 0):
        raise ct.ControlArgument(
            f"{name}: expected (width, height) in inches, two positive "
            f"numbers, got {_short(value)}")
    return tuple(float(v) for v in arr)


def positive_float(value, name, what='a positive number'):
    """Check a tolerance or step (a real number > 0; not text).

    `what` describes the expected value in the message.
    """
    if isinstance(value, (str, bytes, bool, np.bool_)) or np.iscomplexobj(value):
        raise ct.ControlArgument(
            f"{name}: expected {what}, got {_short(value)}")
    try:
        val = float(value)
    except (TypeError, ValueError):
        raise ct.ControlArgument(
            f"{name}: expected {what}, got {_short(value)}") from None
    if not np.isfinite(val) or val <= 0:
        raise ct.ControlArgument(
            f"{name}: expected {what}, got {_short(value)}")
    return val


#: The tightest relative residual a solve can be asked for: a few
#: roundings of H, below which no iteration gets
MIN_TOLERANCE = 1e-15


def relative_tolerance(value, name):
    """A solve's tolerance, relative to the size of the equation's terms
    (``max(|G V|, |dhat|, |H|)``): in [`MIN_TOLERANCE`, 1), where rounding
    can reach it and it still asks for something."""
    what = (f"a relative tolerance in [{MIN_TOLERANCE:g}, 1) (the residual "
            f"is relative to the size of the equation's terms, max(|G V|, "
            f"|dhat|, |H|): rounding cannot reach less, and 1 or more "
            f"accepts any iterate)")
    val = positive_float(value, name, what)
    if not MIN_TOLERANCE <= val < 1:
        raise ct.ControlArgument(f"{name}: expected {what}, got "
                                 f"{_short(value)}")
    return val


def choice(value, name, options):
    """Check that `value` is one of `options`."""
    try:
        found = bool(value in options)
    except (TypeError, ValueError):     # unhashable or array-valued input
        found = False
    if not found:
        raise ct.ControlArgument(
            f"{name}: expected one of {sorted(options)}, got {_short(value)}")
    return value


def _probes(size, signs):
    """Deterministic probe vectors of `size` entries: zero, then spread
    values of each sign in `signs` (distinct entries, so that a swapped or
    mixed component shows)."""
    spread = np.linspace(0.3, 0.9, size)
    return [np.zeros(size)] + [sign * spread[::(1 if sign > 0 else -1)]
                               for sign in signs]


def continuous_system(sys, name, why=None):
    """A plant or model: a continuous-time `NonlinearIOSystem` (``ct.nlsys``,
    ``ct.ss``, `compilable_system`), not a transfer function, which has no
    states to follow.  `why`, if given, ends the message (the cause where
    the need is the caller's)."""
    if not isinstance(sys, ct.NonlinearIOSystem) or not sys.isctime():
        raise ct.ControlArgument(
            f"{name}: expected a continuous-time NonlinearIOSystem, got "
            f"{_short(sys)}" + (f"; {why}" if why else ""))
    return sys


def ragged_hint(error):
    """The hint for numpy's error on a list that holds an array, as a model
    writing ``[x[1], -x[0] + u]`` with ``u`` the input vector ("" for
    another error)."""
    text = str(error)
    return ("; a list holding an array (as [x[1], -x[0] + u]) is ragged: "
            "index the input (u[0])") if "sequence" in text or \
        "inhomogeneous" in text else ""


def check_state_output(sys, name, n, m):
    """A plant or nominal model: continuous time, n states, m inputs, y = x.

    ``y = x`` is checked at several states and inputs (zero and nonzero
    deterministic probes), so that an output with feedthrough (``y = x +
    D u``) or one that only matches at ``u = 0`` is refused, naming the
    block and the probe where it differs.  Build time only: 9 output and
    3 update evaluations.
    """
    continuous_system(sys, name)
    if (sys.nstates, sys.ninputs, sys.noutputs) != (n, m, n):
        raise ct.ControlDimension(
            f"{name}: expected {n} states, {m} inputs and {n} outputs (the "
            f"state), got {sys.nstates} states, {sys.ninputs} inputs and "
            f"{sys.noutputs} outputs")
    states = _probes(n, (1.0, -1.0))[1:] + [np.linspace(-0.5, 0.7, n)]
    for x in states:
        # the probes are states of no particular plant (1 K, -1 K): an
        # Arrhenius term may overflow there, which says nothing of its size
        try:
            with np.errstate(all='ignore'):
                rates = np.shape(sys.updfcn(0.0, x, np.zeros(m), sys.params))
        except ArithmeticError:
            continue
        except ValueError as error:
            raise ct.ControlArgument(
                f"{name}: its update function returns no array of {n} "
                f"values ({str(error)[:80]}){ragged_hint(error)}") from error
        if int(np.prod(rates)) != n:
            raise ct.ControlDimension(
                f"{name}: its update function returns {int(np.prod(rates))} "
                f"values (shape {rates}) for {n} states")
    if sys.outfcn is None:
        return                      # python-control outputs the state
    for x in states:
        for u in _probes(m, (1.0, -1.0)):
            y = np.asarray(sys.output(0.0, x, u), dtype=float).reshape(-1)
            if y.shape != (n,) or not np.allclose(y, x, rtol=1e-9,
                                                  atol=1e-12):
                feed = "" if not u.any() else (
                    "; it matches at u = 0, so the output depends on the "
                    "input (feedthrough)" if np.allclose(
                        np.asarray(sys.output(0.0, x, np.zeros(m)),
                                   dtype=float).reshape(-1), x,
                        rtol=1e-9, atol=1e-12) else "")
                raise ct.ControlArgument(
                    f"{name}: expected the outputs to be the state (y = x) "
                    f"at every state and input, got y = {_short(y)} at "
                    f"x = {_short(x)}, u = {_short(u)}{feed}")


def all_finite(y):
    """Whether every entry of the float array `y` is finite.

    A finite dot product of `y` with itself means all finite and costs
    less to test (0.8 us against 2.4 us for ``np.isfinite(y).all()`` here;
    ``flat.dot(flat)``, since the ``@`` operator costs 0.5 us more on small
    vectors); the exact test runs only when it is not finite (NaN, inf, or
    an overflow of finite values).
    """
    flat = y.ravel()
    return math.isfinite(flat.dot(flat)) or bool(np.isfinite(flat).all())


def time_points(T, name):
    """Time points: finite, strictly increasing, at least two."""
    T = as_finite_array(T, name)
    if T.ndim != 1 or T.size < 2:
        raise ct.ControlDimension(
            f"{name}: expected a vector of at least two times, got shape "
            f"{T.shape}")
    if np.any(np.diff(T) <= 0):
        raise ct.ControlArgument(
            f"{name}: expected strictly increasing times, got {_short(T)}")
    return T


def state_indices(value, n, name):
    """Distinct state indices in ``[0, n)``, at least one, as a tuple of
    ints (an int, or a sequence of them; not bool, float or text)."""
    items = list(value) if isinstance(value, (list, tuple, range,
                                               np.ndarray)) else [value]
    found = []
    for item in items:
        if isinstance(item, (bool, np.bool_)):
            found = None
            break
        try:
            found.append(operator.index(item))
        except TypeError:
            found = None
            break
    if not found or any(not 0 <= i < n for i in found) or \
            len(set(found)) != len(found):
        raise ct.ControlArgument(
            f"{name}: expected distinct state indices in [0, {n}) (an int or "
            f"a list of ints, at least one), got {value!r}")
    return tuple(found)
