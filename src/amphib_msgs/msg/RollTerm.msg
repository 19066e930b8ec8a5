# One identified coefficient of a roll-decay model term (amphib_rollid).
string term          # term name, e.g. quadratic_damping
string name          # coefficient key, e.g. d/Ix
string unit          # e.g. 1/rad, 1/s^2
float64 value
float64 ci_low       # 95 % confidence interval
float64 ci_high
