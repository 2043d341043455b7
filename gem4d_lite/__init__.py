"""gem4d_lite: GEM-4D (geometry-enhanced video world models for robot manipulation) at laptop scale.

Subpackages follow the layers of docs/design.md §3, bottom first (a module imports only its own layer
and the ones before it; tests/test_layers.py holds the list): ``paths``; ``geometry``, ``metrics``,
``flow``; ``world``; ``data``, ``tiny_data``; ``models``; ``checkpoints``; ``aids``; ``train``;
``eval``; ``viz``; ``studies``, ``bench``, ``exercises``, ``solutions``, ``notebook_html``; ``cli``.
"""

__version__ = "0.1.0"
