"""The per-target geolocation EKF of Eqs. (10)-(12), batched over targets, and ``tracker_node``."""
