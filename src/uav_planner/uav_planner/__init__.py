"""Sensor management and path planning: the policy contract and registry, the DWG/MPC gimbal
manager (Eqs. (17), (18)), the paths of Eqs. (19)-(23), ``holdall``, and their two nodes.
"""
