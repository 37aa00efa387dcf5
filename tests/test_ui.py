"""No tests: the add-on UI tests are in test_ui_panel.py, test_ui_operators.py and
test_ui_import_save.py, their shared fixtures and helpers in helpers.py.

This module only re-exports those under the names that test_ui_everyday.py and
test_render_batch.py still import from ``test_ui``; it can go once they import from helpers.
"""

from helpers import FakeLayout, addon, loaded
from helpers import render_pixels as _render_pixels
from helpers import structure_items as _items

__all__ = ["FakeLayout", "_items", "_render_pixels", "addon", "loaded"]
