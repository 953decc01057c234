"""The stages that bend the sketch: the GHF itself (the flow), Newton, the steady solve and
its adaptive refinement.
"""
