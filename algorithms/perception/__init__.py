"""Macro-observation experiments (docs/SPEC.md §3.9): ``algo=hbni_filtering``, the classification filters compared
on classifier output streams."""

from algorithms.perception.filtering import HBNIFiltering

__all__ = ["HBNIFiltering"]
