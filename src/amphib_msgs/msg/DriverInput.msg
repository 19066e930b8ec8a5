# Typed driver input from the cockpit (or a scripted profile) to amphib_dynamics/sim.
std_msgs/Header header
float64 throttle     # 1, 0..1
float64 brake        # 1, 0..1
float64 steering     # 1, -1 (right) .. +1 (left), REP-103 yaw sense
uint8 MODE_AUTO=0    # propulsion chosen by phase (tracks on land, water jets afloat)
uint8 MODE_LAND=1
uint8 MODE_WATER=2
uint8 propulsion_mode
int8 gear            # 1, 0 = neutral, 1..N forward, -1 reverse
