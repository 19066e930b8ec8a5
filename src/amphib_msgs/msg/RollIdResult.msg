# Result of a roll free-decay identification (amphib_rollid, paper eqs. 9-12).
std_msgs/Header header
string source             # trial name / topic
string[] terms            # model terms, e.g. [linear_damping, linear_restoring, quadratic_damping]
string equation           # fitted model as text
string optimizer          # ga | fast | auto
RollTerm[] params
float64 t_release         # s, release instant in the source's time base
float64 duration          # s, fitted window
float64 offset            # rad, heel at rest removed
float64 natural_period    # s
float64 damping_ratio     # 1, equivalent linear at the initial amplitude
float64 nrmse             # 1, RMS(measured - free run) / (max - min)
float64 rmse_deg          # deg
float64 rer_linear        # 1, relative error rate of the linear equation (Fig. 6)
float64 rer_model         # 1, relative error rate of the identified model (Fig. 6)
float64 aic
float64 bic
RollSegment[] segments
string[] warnings
