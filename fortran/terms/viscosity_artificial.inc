! Artificial viscosity (Monaghan 1992), a pressure-like pair term:
!   Pi_ij = -alpha c_bar mu_ij / rho_bar,  mu_ij = h v_ij.r_ij / (r^2 + eta^2) for approaching pairs
! added to the pair coefficient as coef - Pi_ij (upstream SPHysics' ivisc = 1). min() instead
! of a branch: receding pairs add exactly zero.
! reads: c_i, n_sound, vdotr, inv_r2eta, inv_rho_bar
! adds: coef
!@ locals
real(rk) :: c_i, mu
!@ start
c_i = sound(i)
!@ coef
mu = real(ker%h, rk) * min(vdotr, 0.0_rk) * inv_r2eta
coef = coef - real(prm%alpha, rk) * 0.5_rk * (c_i + n_sound(k)) * mu * inv_rho_bar
