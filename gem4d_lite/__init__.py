"""gem4d_lite: GEM-4D (geometry-enhanced video world models for robot manipulation) at laptop scale.

Subpackages follow the arrows of DESIGN.md: ``geometry`` <- ``world`` <- ``viz``.
"""

__version__ = "0.1.0"
