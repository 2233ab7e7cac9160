"""Sphinx configuration of the choicelfd documentation (``make docs``).

The pages are Markdown (MyST); the API reference is generated from the docstrings (autodoc,
autosummary, numpydoc) of ``choicelfd.__all__`` and of its subpackages' ``__all__``.
"""

from __future__ import annotations

import re
from typing import Any

import choicelfd
from choicelfd import __version__

project = "choicelfd"
author = "The choicelfd developers"
copyright = "the choicelfd developers, BSD 3-Clause"
version = release = __version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "numpydoc",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
# figures/ and measurements/ hold committed results (tables, JSON, images) that the pages link
# or include; they are not pages of their own.
exclude_patterns = ["_build", "figures", "measurements"]
templates_path = ["_templates"]

# The console's JSON API page is written separately; its toctree entry is a glob, so the site
# builds with or without it.
suppress_warnings = ["toc.empty_glob"]

# MyST: anchors for headings down to level 3 (links such as `page.md#a-heading`).
myst_heading_anchors = 3
myst_enable_extensions = ["colon_fence"]

# The API reference: a page per public object, members as their module's __all__ lists them.
autosummary_generate = True
autosummary_ignore_module_all = False
# A subpackage's page links the names it shares with the top level instead of documenting
# them twice.
autosummary_context = {"top_level": [n for n in choicelfd.__all__ if not n.startswith("_")]}
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_typehints = "none"  # numpydoc's Parameters sections carry the types
autodoc_member_order = "bysource"
autoclass_content = "class"

# numpydoc: one section style for every docstring; members are listed by autodoc, not by
# numpydoc's own tables (those need a page per member).
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_validation_checks: set[str] = set()

html_theme = "alabaster"
html_title = f"choicelfd {release}"
html_static_path: list[str] = []
html_theme_options = {
    "description": "Interactive learning from demonstration with equivalent action choices",
    "fixed_sidebar": True,
    "page_width": "1180px",
    "sidebar_width": "250px",
}
html_sidebars = {"**": ["about.html", "navigation.html", "relations.html", "searchbox.html"]}


def _skip_member(
    app: object, what: str, name: str, obj: object, skip: bool, options: object
) -> bool:
    """Leave out scikit-learn's generated metadata-routing setters (``set_fit_request`` ...).

    scikit-learn adds them to every estimator class with a descriptor; they are its machinery,
    documented there, not this library's API.
    """
    return skip or bool(_SK_REQUEST.fullmatch(name))


_SK_REQUEST = re.compile(r"set_\w+_request")


def setup(app: Any) -> None:
    app.connect("autodoc-skip-member", _skip_member)
