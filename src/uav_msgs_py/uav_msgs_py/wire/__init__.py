"""The wire layer: messages of the graph <-> the cores' numpy types, in one place.

* :mod:`~uav_msgs_py.wire.cloud`: the PointCloud2 codec (field lists <-> numpy structured arrays);
* :mod:`~uav_msgs_py.wire.readers`: one reader per stream (``*_from_msg``), for an rclpy message
  or a rosbags message alike;
* :mod:`~uav_msgs_py.wire.cdr`: readers of serialised bytes (Odometry, any message's stamp);
* :mod:`~uav_msgs_py.wire.writers`: one writer per stream (``*_to_msg``), the only module that
  imports message classes (importing this package imports none).

Each stream of the graph has one pair of functions, ``*_to_msg`` and ``*_from_msg``.  The
numpy side is the cores' state types (:mod:`uav_msgs_py.geometry.states`: NED, FRD, seconds);
the message side is REP-103 (``map`` is ENU, ``base_link`` is FLU).  Every function validates
its input and raises :class:`~uav_msgs_py.errors.MalformedMessageError`, naming the field, on
a wrong shape, layout, frame id or a NaN/inf value, so bad input never reaches a filter.

Message layouts (the contract; the node writers and any foreign node depend on them):

* **time**: ``builtin_interfaces/Time`` from float seconds by integer nanoseconds,
  ``t_ns = round(t_s * 1e9)``; back as ``t_ns / 1e9`` (correctly rounded).  Times that are a
  whole number of nanoseconds (``t_s = k * Ts_ns / 1e9``) round-trip bit for bit; match
  lockstep stamps with ``stamp_ns`` (integers), never with float equality.
* **PointCloud2** (generic: :func:`~uav_msgs_py.wire.cloud.encode_points` /
  :func:`~uav_msgs_py.wire.cloud.decode_points`, :func:`~uav_msgs_py.wire.writers.cloud_to_msg`):
  ``height = 1``, ``width = n``, little endian, fields packed in the listed order with no padding
  (``point_step`` = sum of field sizes; a field with ``count = c`` is ``c`` consecutive values,
  a numpy sub-array field of shape ``(c,)``), ``is_dense = True``; the data is the numpy
  structured array's bytes, so the round trip is exact.  An empty list is a cloud with ``width = 0``
  that still carries its fields.
* **tracks** (``/<uav>/tracks``, frame ``map``, stamp ``t_s``): ``TRACK_FIELDS`` =
  ``id`` (int32), then float64 ``x, y, z, vx, vy, range, last_seen`` and ``cov``, one float64
  field with ``count = 25`` (offset 60): the full 5x5 covariance in the ENU order
  ``[x, y, vx, vy, range]``, row major (``cov[0] = P_xx, cov[1] = P_xy, ..., cov[24] =
  P_range_range``): 9 fields, point_step 260 bytes (one field rather than 25 named ones: a
  subscriber builds a ``PointField`` object per field of every message it receives).
  ``x = x_e``, ``y = x_n``, ``z = 0`` (flat ground), ``vx = v_e``, ``vy = v_n``,
  ``range = L`` (Eq. (10)), ``last_seen`` in seconds (``-inf`` when never measured; the only
  field allowed to be non-finite, and only ``-inf``).  All 25 entries rather than the 15 of
  the upper triangle: the round trip is then bit exact for any matrix the filter holds, even
  one that is asymmetric in its last bit, so the graph and the in-process pipeline compute
  with identical numbers.
  Readers also accept ``TRACK_FIELDS_LEGACY`` (bags recorded before ``cov`` was one field):
  the same bytes, the 25 entries named ``cov_<row>_<col>``.
* **targets** (``/world/targets``, frame ``map``): ``TARGET_FIELDS`` = ``id`` (int32),
  float64 ``x, y, z, vx, vy`` (ENU; ``z = 0``).
* **detections** (``/<uav>/camera/detections``, frame ``<uav>/camera_optical``):
  ``DETECTION_FIELDS`` = ``id`` (int32), float64 ``u, v``: standard image coordinates in
  pixels from the image's top-left corner, ``u = cx + eps_x``, ``v = cy + eps_y``, with the
  principal point ``(cx, cy)`` of CameraInfo's K (``(W/2, H/2)``, ``principal_point_px``);
  the paper's ``eps`` of Eq. (3) is measured from the centre.  (Adding ``cx`` costs the last
  bit or so: ~1e-13 px.)  No usable flag here: an empty cloud is "nothing seen", and whether
  the frame could see at all is the gimbal's ``usable`` flag in JointState, stamped alike.
* **nav / truth** (``nav_msgs/Odometry``): ``header.frame_id = 'map'``, ``child_frame_id =
  '<uav>/base_link'``; position ENU; orientation the quaternion of the FLU body w.r.t. ENU;
  ``twist.twist.linear`` is the velocity **in the child frame (FLU body)**, as the message
  definition and REP-105 say (rotated with the message's own quaternion, so reader and writer
  use one rotation); ``twist.twist.angular`` is zero (not carried).  ``pose.covariance``
  (6x6, row major over ``x, y, z, rot_x, rot_y, rot_z``) is diagonal: the NED position
  variances permuted to ENU, then the roll, pitch, yaw variances (equal in FRD/NED and
  FLU/ENU: the angles differ only by sign and offset).  ``twist.covariance``: the linear block
  is ``R^T diag(sigma_v_enu^2) R`` (the NED velocity variances rotated into the body frame),
  the angular block zero.  Truth carries zero covariance.
* **gimbal** (``/<uav>/gimbal/joint_states``): ``name = ['gimbal_azimuth',
  'gimbal_elevation']``, ``position = [azimuth_rad, elevation_rad]`` (Eq. (1), relative to the
  body), ``velocity = []``, ``effort = [u, u]`` with ``u = 1.0`` when the frame is usable and
  ``0.0`` during a pose change.  The reader finds joints by name; an empty effort means usable.
* **point of interest / goal** (``geometry_msgs/PointStamped``, frame ``map``): ENU point.
* **cues** (``/world/cues``, frame ``map``): ``CUE_FIELDS`` = ``id`` (int32), float64
  ``x, y, vx, vy`` (ENU) and the 1-sigma cue errors ``sigma_p`` (m), ``sigma_v`` (m/s), >= 0.
* **camera_info**: pinhole without distortion: ``distortion_model = 'plumb_bob'``,
  ``d = [0] * 5``, ``k = [f, 0, cx, 0, f, cy, 0, 0, 1]``, ``r = I``, ``p = [f, 0, cx, 0, 0, f,
  cy, 0, 0, 0, 1, 0]`` with ``cx = W/2``, ``cy = H/2``; frame ``<uav>/camera_optical``.
  CameraInfo has no range: ``range_m`` travels as a parameter (scenario file).
"""

