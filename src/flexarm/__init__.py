"""flexarm: compiled dynamics of serial robot arms with flexible links.

Importing flexarm does not import SymPy: SymPy is needed only to generate a model.
"""
from .robot import FAMILIES, Joint, Link, ModeCounts, Robot, Section

__version__ = "0.1.0"
__all__ = ["FAMILIES", "Joint", "Link", "ModeCounts", "Robot", "Section", "__version__"]
