! Laminar viscosity, Lo & Shao (2002) (upstream SPHysics' ivisc = 2):
!   dv_i/dt = + sum_j m_j 4 nu0 r_ij.grad W / ((rho_i + rho_j)(r^2 + eta^2)) v_ij
! with v_ij the velocity the viscous terms see (dvv: the wall's no-slip ghost velocity).
! reads: n_mass, drp, gradw, dvv, inv_rho_bar, inv_r2eta
! adds: t_acc
!@ locals
real(rk) :: lam
!@ pair
lam = 2.0_rk * real(prm%nu0, rk) * inv_rho_bar * sum(drp * gradw) * inv_r2eta
do a = 1, ndim
  t_acc(k, a) = t_acc(k, a) - (n_mass(k) * lam) * dvv(a)
end do
