"""Model-following neuro-adaptive control as python-control blocks.

The method of Padhi, Unnikrishnan and Balakrishnan (2007): a nominal
controller designed for a nominal model, an online approximate system, and
per-channel linear-in-weights networks trained by a Lyapunov-based law, so
the actual plant follows the nominal model.
"""

from .basis import (Factor, TrigFactor, SineFactor, PolynomialFactor,
                    KroneckerBasis)
from .networks import ChannelNetworks
from .model import ModelSplit, split_model, control_case
from .solver import (SolverStatus, SolveResult, ControlSolveError,
                     solve_fixed_point)
from .controller import create_model_following_controller
from .approximate import create_approximate_system
from .adaptive_law import create_adaptive_law
from .nominal import create_lqr_controller
from .loop import AdaptiveLoop, create_adaptive_loop
from .analysis import signal, signals, weight_history, learning_target, rms

__version__ = '0.1.0'

__all__ = [
    'Factor', 'TrigFactor', 'SineFactor', 'PolynomialFactor',
    'KroneckerBasis', 'ChannelNetworks', 'ModelSplit', 'split_model',
    'control_case', 'SolverStatus', 'SolveResult', 'ControlSolveError',
    'solve_fixed_point', 'create_model_following_controller',
    'create_approximate_system', 'create_adaptive_law',
    'create_lqr_controller', 'AdaptiveLoop', 'create_adaptive_loop',
    'signal', 'signals', 'weight_history', 'learning_target', 'rms',
]
