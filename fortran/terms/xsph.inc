! XSPH velocity correction (Monaghan 1989), without its factor eps (sph_integrators):
!   v_hat_i = -sum_j m_j v_ij W_ij / rho_bar,  rho_bar = (rho_i + rho_j) / 2
! reads: n_mass, w, inv_rho_bar, dv
! sets: t_xsph
!@ pair
do a = 1, ndim
  t_xsph(k, a) = (n_mass(k) * w * inv_rho_bar) * dv(a)
end do
