! Pressure gradient, symmetric (conservative) form:
!   dv_i/dt = -sum_j m_j (P_i/rho_i^2 + P_j/rho_j^2) grad_i W_ij
! (Monaghan 1992; upstream SPHysics). The pair coefficient coef starts here as
! P_i/rho_i^2 + P_j/rho_j^2; pressure-like terms (artificial viscosity, the isotropic SPS stress)
! change it in their coef section, and this term's slot applies it. The slots hold the negative
! of the acceleration (the frame's sums flip the sign).
! reads: pr_i, n_pr, n_mass, gradw
! sets: coef, t_acc
!@ coef
coef = pr_i + n_pr(k)
!@ pair
do a = 1, ndim
  t_acc(k, a) = (n_mass(k) * coef) * gradw(a)
end do
