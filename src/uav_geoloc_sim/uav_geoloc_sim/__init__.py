"""The simulated world and the study harness: scenarios, world and sensor, the in-process pipeline,
scoring, the Monte Carlo experiment, bags and reports; ``world_node``, ``sensor_node``, ``tf_node``.
"""
