"""Model answers to the notebooks' exercises, one module per notebook (``solutions.nb01`` ... ``solutions.nb04``).

Each function has the name and signature of the stub in its notebook. Look here only after trying;
``gem4d_lite.exercises`` checks any answer against a reference computed by the package.
"""

__all__ = ["nb01", "nb02", "nb02b", "nb02c", "nb03", "nb04"]
