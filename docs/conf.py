"""Sphinx configuration for neuroadapt_ctrl."""

import os
import sys

import matplotlib

matplotlib.use('Agg')
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

import neuroadapt_ctrl  # noqa: E402

project = 'neuroadapt_ctrl'
author = 'the neuroadapt_ctrl developers'
copyright = '2026, ' + author
release = version = neuroadapt_ctrl.__version__

extensions = [
    'sphinx.ext.autodoc',
    'sphinx.ext.autosummary',
    'sphinx.ext.mathjax',
    'sphinx-mathjax-offline',   # bundles MathJax: the site renders offline
    'numpydoc',
    'matplotlib.sphinxext.plot_directive',
]

exclude_patterns = ['_build', 'conftest.py']
html_theme = 'pydata_sphinx_theme'
html_theme_options = {'navigation_with_keys': False}
html_static_path = []
html_title = 'neuroadapt_ctrl'

autosummary_generate = True
autodoc_default_options = {'members': False}
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_validation_checks = set()
# Names in backticks inside docstrings are code, not cross-references
default_role = 'literal'

plot_working_directory = HERE
plot_include_source = True
plot_html_show_source_link = False
plot_html_show_formats = False
plot_formats = [('png', 100)]
plot_rcparams = {'figure.max_open_warning': 0}
