! Tensile correction (Monaghan 2000; upstream SPHysics' i_tensile), a repulsion between close
! pairs under tension, in the pressure term:
!   dv_i/dt = -sum_j m_j (R_i + R_j) (W_ij / W(dp))^4 grad_i W_ij,  R = tensile_r(P/rho^2)
! reads: n_mass, pr_i, n_pr, t_w, t_f, drl
! adds: t_acc
!@ slots
do k = 1, m
  t_acc(k, :) = t_acc(k, :) + (n_mass(k) * (real(tensile_r(real(pr_i, wp)), rk) + real(tensile_r(real(n_pr(k), wp)), rk)) &
                * (t_w(k) * real(prm%inv_w_dp, rk))**4 * t_f(k)) * drl(k, :)
end do
