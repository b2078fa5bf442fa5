! Laminar viscosity, Morris, Fox & Zhu (1997), eq. (8) with mu = rho nu0 (physics.viscosity =
! "laminar_morris"):
!   dv_i/dt = + sum_j m_j (mu_i + mu_j) / (rho_i rho_j) r_ij.grad_i W_ij / (r^2 + eta^2) v_ij
! It differs from Lo & Shao's (viscosity_laminar.inc) only in the density weight,
! (rho_i + rho_j) / (rho_i rho_j) instead of 4 / (rho_i + rho_j): the same at equal densities.
! v_ij is the velocity the viscous terms see (dvv: the wall's no-slip ghost velocity).
! reads: rho_i, n_rho, n_mass, drp, gradw, dvv, inv_r2eta
! adds: t_acc
!@ locals
real(rk) :: lam
!@ pair
lam = real(prm%nu0, rk) * (rho_i + n_rho(k)) / (rho_i * n_rho(k)) * sum(drp * gradw) * inv_r2eta
do a = 1, ndim
  t_acc(k, a) = t_acc(k, a) - (n_mass(k) * lam) * dvv(a)
end do
