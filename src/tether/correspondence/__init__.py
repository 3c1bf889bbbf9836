"""Correspondence backends behind one :class:`~tether.correspondence.base.Matcher` interface."""

from tether.correspondence.base import Matcher, MatchResult, View

__all__ = ["MatchResult", "Matcher", "View"]
