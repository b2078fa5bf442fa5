! The SPS stress of the eddy-viscosity form, isotropic (tau = t I, sph_turbulence): a
! pressure-like pair term
!   dv_i/dt = + sum_j m_j (t_i/rho_i^2 + t_j/rho_j^2) grad_i W_ij
! added to the pair coefficient (sps_tau(1, :) holds t/rho^2).
! reads: n_tau, sgn2
! adds: coef
!@ locals
real(rk) :: tau1_i
!@ image
tau1_i = sps_tau(1, i) * sgn2(1)
!@ coef
coef = coef - (tau1_i + n_tau(k))
