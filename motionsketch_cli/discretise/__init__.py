"""How the curve is cut: the discretisations behind one base (second-order differences,
Chebyshev collocation) and the covariant residual on them.
"""
