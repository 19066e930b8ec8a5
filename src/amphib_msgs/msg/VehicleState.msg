# Full state of the simulated amphibious vehicle, published by amphib_dynamics/sim.
# Frames: pose in `odom` (ENU, REP-105), body quantities in `base_link` (x fwd, y left, z up).
std_msgs/Header header

# Phase of the water-entry sequence (paper sec. 3.2).
uint8 LAND=0
uint8 RAMP_STAGE1=1   # on the ramp, buoyancy moment < gravity moment (eq. 7)
uint8 RAMP_STAGE2=2   # pitching over the contact edge (eq. 8)
uint8 AFLOAT=3
uint8 phase
string phase_name

# Run state of the simulation (console-controlled).
uint8 RUN_IDLE=0
uint8 RUN_RUNNING=1
uint8 RUN_PAUSED=2
uint8 run_state

float64 sim_time            # s, since reset

# Force breakdown along the direction of travel, N (positive = helps motion,
# resistances reported as positive magnitudes).
float64 traction            # N, track traction actually transmitted (eq. 1, 3)
float64 traction_demand     # N, driveline demand before the adhesion cap
float64 adhesion_limit      # N, u_R * F_N (eq. 3)
bool slip                   # true when the track force asked for (driveline demand minus brake) exceeds the adhesion limit u_R F_N
float64 bulldozing_resistance  # N, head/bulldozing resistance F_BUG (eq. 4)
float64 compaction_resistance  # N, Bekker compaction (rolling) resistance
float64 air_drag            # N, F_L (eq. 6)
float64 grade_force         # N, (F_G - Q) sin(gamma_h): weight less buoyancy along the slope seen along the heading (eqs. 1, 7), + down-slope
float64 buoyancy            # N, Q (eq. 7, 8)
float64 ground_support      # N, F_N (eq. 7, 8)
float64 wave_force          # N, F_WAV (eq. 7, 8)
float64 water_resistance    # N, hull resistance afloat
float64 thrust              # N, water propulsion thrust

float64 sinkage             # m, Bekker sinkage t_g (eq. 5)
float64 speed               # m/s, CG velocity along body x (forward), every phase
float64 roll                # rad, about body x (REP-103: positive = left side up)
float64 pitch               # rad, about body y (REP-103: positive = bow down)
float64 draft               # m, depth of the hull keel below the water surface (0 on land)
