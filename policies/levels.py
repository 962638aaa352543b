"""The highest recursive level a reference policy reasons at.

Its own module so that the registry, which builds the policies lazily, and the policies, which
check their levels against it, both import it without importing each other.
"""

MAX_LEVEL = 4
"""Levels run 0 ... ``MAX_LEVEL``; an estimating walker acts at most at this level."""
