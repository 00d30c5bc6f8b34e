# Parameters of the example `controller` node:  controller --ros-args --params-file config/controller.yaml
# Tuned for the seed line at 300 km/h (bench/bench_controller.py). learning_period_m must be the span length of
# the line being simulated (63 m on the seed line); 0 turns the span-periodic learning term off (PI(D) only).
/**:
  ros__parameters:
    setpoint_n: 150.0            # about the passive mean contact force at 300 km/h on the seed line
    kp: 0.0                      # [N/N]
    ki: 0.5                      # [1/s]
    kd: 0.0                      # [s]
    lowpass_hz: 20.0             # on the measured contact force (the EN 50318 analysis band)
    max_force_n: 200.0           # command saturation
    panhead_damping_ns_m: 0.0    # extra damping on the panhead velocity; 0 = off
    learning_period_m: 63.0
    learning_gain: 0.5
    learning_lead_s: 0.08
    learning_bin_m: 0.25
    learning_smoothing_m: 1.5
