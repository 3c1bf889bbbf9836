"""Correspondence backends behind one :class:`~tether.correspondence.base.Matcher` interface."""

from tether.correspondence.base import MatchResult, Matcher, View

__all__ = ["MatchResult", "Matcher", "View"]
