# 'team3': the canonical 'paper' scenario (paper.yaml, where every value's source is given) flown
# by three aircraft: the same targets, target motion, noise, camera and kinematics; only the
# `uavs` and `comms` sections below are new.
#
# Where they start and why: the 500 m x 500 m block is split into three north-south strips
# 167 m wide and each aircraft starts over the centre of one: uav0 at the origin (where the
# paper's single UAV starts), uav1 at (N, E) = (0, -166.7) m, uav2 at (0, +166.7) m.  From the
# first frame every point of the block is then within about 265 m (horizontal) of some
# aircraft, about the 250 m camera range.  Headings are drawn per run from each aircraft's own
# kinematics stream, as the paper's single UAV's is.  All fly at the paper's 100 m (there is no
# collision model: the aircraft are points).
name: team3
duration_s: 100.0            # paper: runs of 100 s
frame_rate_hz: 10.0          # Beard and McLain camera, 10 fps (Ts = 0.1 s)
substeps: 10                 # dynamics integrated with 10 sub-steps per frame

targets:
  count: 5                   # paper
  speed_mps: 5.0             # paper
  turn_angle_deg: 90.0       # piecewise linear (paper); +-90 deg turns (chosen)
  turn_interval_min_s: 20.0  # chosen
  turn_interval_max_s: 40.0  # chosen
  area_half_width_m: 250.0   # 500 m x 500 m urban block centred on the origin (chosen)

uav:
  speed_mps: 13.0            # paper
  altitude_m: 100.0          # paper
  bank_limit_deg: 45.0       # Beard and McLain
  roll_gain_per_s: 2.0       # k_phi of Eq. (15) (chosen: roll time constant 0.5 s)
  course_gain: 1.0           # phi_c = sat(k (psi_c - psi)), rad of bank per rad of course error

camera:
  fov_deg: 30.0              # chosen, as Stone Soup's sensor-management tutorial
  width_px: 640
  height_px: 640
  range_m: 250.0             # paper
  pixel_sigma_px: 2.0        # Beard and McLain camera parameters

gimbal:
  gain_per_s: 10.0                 # P control of Eq. (6), k_az = k_el = 10
  slew_time_s: 2.0                 # paper: 2 s to change the pose
  slew_threshold_fov_fraction: 0.25  # a re-aim of more than a quarter FOV is a pose change (chosen)

navigation:
  gps_sigma_m: 0.21          # Gauss-Markov driving noise, north and east (Beard and McLain)
  gps_sigma_down_m: 0.40     # Gauss-Markov driving noise, down (Beard and McLain)
  gps_tau_s: 1100.0          # Gauss-Markov time constant (Beard and McLain): ~5 m slow drift
  gps_rate_hz: 1.0           # GPS fixes at 1 Hz, held between fixes
  roll_sigma_deg: 1.0        # typical small UAV
  pitch_sigma_deg: 1.0
  yaw_sigma_deg: 2.0
  gimbal_encoder_sigma_deg: 0.5

tracker:
  q_velocity: 0.1            # process noise on velocity, (m/s)^2/s (tuned, documented)
  q_range: 1.0               # process noise on the range state L, m^2/s
  measurement_floor_m: 0.1   # isotropic floor of R: unmodelled terrain / target height (chosen;
                             # keeps R positive definite when every other noise is zero)
  cue_position_sigma_m: 20.0   # initial cue: truth + N(0, 20 m) (chosen)
  cue_velocity_sigma_mps: 2.0  # initial cue: truth + N(0, 2 m/s) (chosen)

decision:
  period_s: 1.0              # a gimbal decision every 1 s (paper is silent)

uavs:                        # the team (optional section; see uav_geoloc_sim/scenario.py)
  - name: uav0
    north_m: 0.0
    east_m: 0.0                # centre of the middle strip (the paper's start)
  - name: uav1
    north_m: 0.0
    east_m: -166.7             # centre of the west strip
  - name: uav2
    north_m: 0.0
    east_m: 166.7              # centre of the east strip

comms:                       # the link between aircraft (optional section): here a perfect one
  range_m: null              # unlimited (the default)
  drop_probability: 0.0      # no message lost (the default)
  latency_frames: 0          # heard in the frame it is sent (the default)
