"""What the plan gives the robot: its controls (eq. 13), the followed path, the error table
and the exact landing.
"""
