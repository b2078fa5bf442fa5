! Density diffusion (Molteni & Colagrossi 2009) between fluid particles, on the density minus its
! hydrostatic part (Fourtakas et al. 2019) so that it does not flatten the hydrostatic profile:
!   d rho_i/dt += delta h c0 sum_j 2 (rho_ji - rho^H_ji) r_ji.grad_i W_ij / (r^2 + eta^2) V_j
!   rho^H_j - rho^H_i = rho0 g (z_i - z_j) / c0^2
! reads: rho_i, n_rho, n_vol, n_fluid, t_f, r2l, t_ie, drl
! adds: t_drho
!@ locals
real(rk) :: ddt, drho_h
!@ slots
do k = 1, m
  drho_h = real(prm%rho0_g_over_c2, rk) * drl(k, ndim)
  ddt = real(prm%delta_h_c0, rk) * 2.0_rk * (n_rho(k) - rho_i - drho_h) * (-t_f(k) * r2l(k)) &
        * t_ie(k) * n_vol(k)
  t_drho(k) = t_drho(k) + ddt * n_fluid(k)
end do
