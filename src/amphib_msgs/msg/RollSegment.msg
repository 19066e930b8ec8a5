# One stage of a segmented identification (paper sec. 4.3, Fig. 8).
float64 t_start      # s
float64 t_end        # s
float64 t_start_std  # s, uncertainty of the boundary
float64 n_over_ix    # 1/s, N/Ix identified in this stage
float64 n_over_ix_lin  # 1/s, N/Ix of the linear equation over the whole decay
float64 eta          # 1, (N/Ix) / (N/Ix)_lin
float64 nrmse        # 1
