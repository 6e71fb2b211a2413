"""Model-following neuro-adaptive control as python-control blocks.

The method of Padhi, Unnikrishnan and Balakrishnan (2007): a nominal
controller designed for a nominal model, an online approximate system, and
per-channel linear-in-weights networks trained by a Lyapunov-based law, so
the actual plant follows the nominal model.  Every public name is
re-exported here, flat, so that ``nac.<name>`` sits beside ``ct.<name>``.
"""

from . import (basis, networks, model, solver, controller, approximate,
               adaptive_law, nominal, reference, loop, analysis, integrators,
               fused, studies, plots, slack, following, actuator, mrac,
               allocation, snac, compiled, fallback, region,
               augmentation, tuning, sampled)
from . import simulate as _simulate     # the module; nac.simulate is the function
from . import compilable as _compilable     # the module; likewise
from .basis import *            # noqa: F401,F403
from .networks import *         # noqa: F401,F403
from .model import *            # noqa: F401,F403
from .solver import *           # noqa: F401,F403
from .controller import *       # noqa: F401,F403
from .approximate import *      # noqa: F401,F403
from .adaptive_law import *     # noqa: F401,F403
from .nominal import *          # noqa: F401,F403
from .reference import *        # noqa: F401,F403
from .loop import *             # noqa: F401,F403
from .analysis import *         # noqa: F401,F403
from .integrators import *      # noqa: F401,F403
from .fused import *            # noqa: F401,F403
from .simulate import *         # noqa: F401,F403
from .studies import *          # noqa: F401,F403
from .plots import *            # noqa: F401,F403
from .slack import *            # noqa: F401,F403
from .following import *        # noqa: F401,F403
from .actuator import *         # noqa: F401,F403
from .mrac import *             # noqa: F401,F403
from .allocation import *       # noqa: F401,F403
from .snac import *             # noqa: F401,F403
from .compilable import *       # noqa: F401,F403
from .compiled import *         # noqa: F401,F403
from .fallback import *         # noqa: F401,F403
from .region import *           # noqa: F401,F403
from .augmentation import *     # noqa: F401,F403
from .tuning import *           # noqa: F401,F403
from .sampled import *          # noqa: F401,F403

__version__ = '0.1.0'

__all__ = [name for module in (basis, networks, model, solver, controller,
                               approximate, adaptive_law, nominal, reference,
                               loop, analysis, integrators, fused, _simulate,
                               studies, plots, slack, following, actuator,
                               mrac, allocation, snac, _compilable, compiled,
                               fallback, region, augmentation, tuning,
                               sampled)
           for name in module.__all__]
