"""Every use of python-control beyond its documented interface, and why.

python-control 0.10 documents systems, `interconnect` and
`input_output_response`; a few things the library needs have no public
form.  Each is listed here, where it is used and why;
``tests/test_private_control.py`` checks every assumption against the
installed python-control, so a release that changes one fails that test,
not a user's run.

The entries are ``(name, where, why)``.
"""

__all__ = []

PRIVATE_USES = (
    ('NonlinearIOSystem._rhs(t, x, u)',
     'fused.py, simulate.py, _signals.py',
     "a block's (or the interconnection's) state derivative at its current "
     "params: the fused plan evaluates each block once per right-hand side, "
     "and nac.simulate steps the loop itself; updfcn(t, x, u, params) "
     "would re-read the params on every call"),
    ('NonlinearIOSystem._out(t, x, u)',
     'fused.py, _signals.py',
     "a block's outputs at its current params, as _rhs"),
    ('NonlinearIOSystem._update_params(params)',
     'fused.py, simulate.py, _signals.py',
     "the params of a run, given once before it integrates, as "
     "input_output_response gives them (FusedSystem extends it to its "
     "blocks)"),
    ('NonlinearIOSystem._current_params',
     'compiled.py',
     "the params a block was last given, packed into the compiled loop's "
     "data"),
    ('InterconnectedSystem.connect_map, input_map, output_map',
     'fused.py',
     "the interconnection's wiring as matrices (outputs read from the "
     "blocks' outputs, then their inputs), from which the fused plan orders "
     "the blocks (no public accessor)"),
    ('copy.copy(InterconnectedSystem) with __class__ = FusedSystem',
     'fused.py',
     "the same interconnection (blocks, maps, signals, params) evaluated by "
     "the plan: a FusedSystem is an InterconnectedSystem whose _rhs and _out "
     "run the plan"),
    ('assigning updfcn and outfcn of a built system',
     '_signals.py, sampled.py, actuator.py',
     "python-control builds them as lambdas and closures, which do not "
     "pickle (process pools need them to); the replacements compute the "
     "same"),
)
