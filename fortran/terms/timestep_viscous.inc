! The pair term of the viscous time-step limit (Monaghan 1992; sph_timestep):
!   visc_rate_i = max_j v_ij.r_ij / (r^2 + eta^2)
! reads: vdotr, inv_r2eta
! sets: t_vmax
!@ pair
t_vmax(k) = vdotr * inv_r2eta
