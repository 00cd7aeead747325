"""The graph's shared language, imported by every node and core.

Numpy geometry of the paper's frames, the wire layer (messages <-> numpy), the topic table, QoS,
parameter specs and the node plumbing every node uses.
"""
