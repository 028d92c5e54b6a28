# compass_walker parameters, ros__parameters under the node names (any namespace: /**/<node>).
#
#   walker bringup --params-file config/walker.yaml      (explicit flags still win over this file)
#   ros2 launch compass_walker walker.launch.py params_file:=<this file>
#   ros2 run compass_walker simulator --ros-args --params-file config/walker.yaml
#
# The values below are the defaults: the paper's Table I robot with semicircular feet, R = 0.5 m,
# walking UVPDW with phi = 0.01 rad (Fig. 8). See docs/topics.md for every parameter.
/**/simulator:
  ros__parameters:
    feet: semicircular        # flat | semicircular | virtual_flat
    radius: 0.5               # foot radius R [m] (0.0 for flat feet)
    slope: 0.0                # ground slope [rad], positive downhill
    mass_hip: 10.0            # m_H [kg]
    mass_leg: 5.0             # m [kg]
    a: 0.5                    # foot to leg mass [m]
    b: 0.5                    # leg mass to hip [m]
    gravity: 9.81             # [m/s^2]
    rate: 500.0               # tick rate [Hz]
    mode: lockstep            # lockstep | realtime
    command_timeout: 0.5      # watchdog [s wall]; 0 disables
    torque_limit: 20.0        # saturation of the applied torques [N m]
    stale_ticks: 2            # realtime: oldest accepted command stamp [ticks behind]
    fall_height: 0.5          # fall when the hip is below fall_height * l
    max_leg_angle: 1.2        # ... or the stance leg is further than this from the normal [rad]
    max_step_time: 3.0        # fall when no heel strike for this long [s sim]
    queue_depth: 1000         # history depth of the reliable state topics
    stats_period: 1.0         # 'stats' status event period [s wall]
    # initial_state: [theta1, theta2, dtheta1, dtheta2]   (default: the limit cycle of initial_gait)
    initial_gait:
      law: uvpdw              # passive | vpdw | ctr | uvpdw
      phi: 0.01               # [rad]
      mu: 2.5

/**/uvpdw_controller:
  ros__parameters:
    phi: 0.01                 # virtual slope [rad] (dynamic)
    torque_limit: 20.0        # [N m] (dynamic)

/**/uvpdw_controller_b:       # the controller swapped in by `walker bringup --swap-at`
  ros__parameters:
    phi: 0.02

/**/ctr_controller:
  ros__parameters:
    phi: 0.02
    mu: 2.5                   # torque ratio u1 / u2 (dynamic)

/**/vpdw_controller:
  ros__parameters:
    phi: 0.02
