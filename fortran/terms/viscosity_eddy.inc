! Laminar + SPS in eddy-viscosity form: the eddy viscosity joins nu0 in the Lo & Shao (2002)
! pair term, which acts on v_ij itself, so it also damps row-by-row slip that the gradient cannot
! see (docs/turbulence.md; sph_turbulence):
!   dv_i/dt = + sum_j m_j 4 (nu0 + nu_ij) r_ij.grad W / ((rho_i + rho_j)(r^2 + eta^2)) v_ij,
!   nu_ij = w (nu_t,i + nu_t,j)   (w = prm%nu_t_weight: 1/2, the arithmetic mean)
! reads: nu_t_i, n_nu_t, n_mass, drp, gradw, dvv, inv_rho_bar, inv_r2eta
! adds: t_acc
!@ locals
real(rk) :: lam, nu_pair, nu_t_i
!@ start
nu_t_i = nu_t(i)
!@ pair
nu_pair = real(prm%nu_t_weight, rk) * (nu_t_i + n_nu_t(k))
lam = 2.0_rk * (real(prm%nu0, rk) + nu_pair) * inv_rho_bar * sum(drp * gradw) * inv_r2eta
do a = 1, ndim
  t_acc(k, a) = t_acc(k, a) - (n_mass(k) * lam) * dvv(a)
end do
