"""gem4d_lite: GEM-4D (geometry-enhanced video world models for robot manipulation) at laptop scale.

Subpackages follow the layers of docs/design.md §3: ``geometry`` <- ``world`` <- ``viz``.
"""

__version__ = "0.1.0"
