! Laminar + SPS in eddy-viscosity form with the harmonic pair mean of the eddy viscosity
! (physics.sps_pair_mean = "harmonic"; Cleary & Monaghan 1999): as viscosity_eddy.inc with
!   nu_ij = 2 nu_t,i nu_t,j / (nu_t,i + nu_t,j) between fluid particles (a jump of nu_t across
!   the kernel passes the flux of the smaller side, as in a series of resistances),
!   nu_ij = (nu_t,i + nu_t,j) / 2 with a wall neighbour.
! reads: nu_t_i, n_nu_t, n_fluid, n_mass, drp, gradw, dvv, inv_rho_bar, inv_r2eta
! adds: t_acc
!@ locals
real(rk) :: lam, nu_pair, nu_t_i
!@ start
nu_t_i = nu_t(i)
!@ pair
nu_pair = n_fluid(k) * (2.0_rk * nu_t_i * n_nu_t(k) / max(nu_t_i + n_nu_t(k), tiny(1.0_rk))) &
          + (1.0_rk - n_fluid(k)) * 0.5_rk * (nu_t_i + n_nu_t(k))
lam = 2.0_rk * (real(prm%nu0, rk) + nu_pair) * inv_rho_bar * sum(drp * gradw) * inv_r2eta
do a = 1, ndim
  t_acc(k, a) = t_acc(k, a) - (n_mass(k) * lam) * dvv(a)
end do
