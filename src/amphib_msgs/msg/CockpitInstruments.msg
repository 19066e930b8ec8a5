# Feed for the simulated cockpit's instruments, 20 Hz.
std_msgs/Header header
float64 speed             # m/s
float64 engine_speed      # rad/s
int8 gear                 # 0 neutral, -1 reverse
uint8 propulsion_mode     # DriverInput.MODE_*
float64 pitch             # rad, REP-103 (positive = bow down)
float64 roll              # rad, REP-103 (positive = left side up)
uint8 phase               # VehicleState phase
bool warn_slip            # the track force asked for (driveline demand minus brake) exceeds the adhesion limit
bool warn_bow_down        # pitch-over at water entry beyond the warning angle
bool warn_heel            # heel beyond the warning angle
string[] warnings         # human-readable active warnings
