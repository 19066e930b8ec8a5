# Feed for the sound-effect system, 20 Hz.
std_msgs/Header header
float64 engine_speed      # rad/s
float64 engine_load       # 1, 0..1
float64 track_speed       # m/s
bool in_water             # any part of the hull wetted
float64 wetted_fraction   # 1, 0..1 immersed share of the hull depth
uint8 EVENT_NONE=0
uint8 EVENT_WATER_CONTACT=1   # first wetting of the hull
uint8 EVENT_SPLASH=2          # bow entry / stage-2 pitch over
uint8 EVENT_AFLOAT=3
uint8 event
