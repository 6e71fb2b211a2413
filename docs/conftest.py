"""Run the documentation's examples with a non-interactive backend."""

import matplotlib

matplotlib.use('Agg')
