"""Implementations of :class:`motionsketch_cli.model.base.Model`, one folder each.
"""
