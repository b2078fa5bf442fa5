! Pressure gradient, corrected difference form (physics.pressure_gradient = "corrected_difference"):
!   S = sum_j V_j (P_j - P_i) grad_i W_ij,  M = -sum_j V_j f r_ij (x) r_ij  (= I in a full support),
!   dv_i/dt = -M^-1 S / rho_i, exact for a linear pressure field (Bonet & Lok 1999's gradient
! correction), blended into the symmetric form (pressure_symmetric.inc, whose pair sum
! ps_i = sum_j m_j (P_i/rho_i^2 + P_j/rho_j^2) grad W is kept here) by the weight wdiff where the
! support is truncated (free surface, splashes): there the correction is ill-conditioned and
! unstable, while the symmetric form's P ~ 0 makes its residue small. M is symmetric: its upper
! triangle is summed, the lower one copied from it before the solve.
! reads: n_vol, n_pr, n_rho, n_mass, pr_i, rho_i, t_f, drl, sgn, sgn2
! adds: acc_i
!@ locals
real(rk) :: pg_i(ndim), kgc_i(ndim * ndim), ps_i(ndim), det_i, wdiff
real(rk) :: l_pg(lanes, ndim), l_ps(lanes, ndim), l_kgc(lanes, ndim * ndim), l_s(lanes)
!@ start
pg_i = 0.0_rk
kgc_i = 0.0_rk
ps_i = 0.0_rk
!@ sums
l_pg = 0.0_rk
l_ps = 0.0_rk
l_kgc = 0.0_rk
!GCC$ novector
do k0 = 0, mp - lanes, lanes
  do l = 1, lanes
    k = k0 + l
    l_t(l) = n_vol(k) * (n_pr(k) * n_rho(k) * n_rho(k) - pr_i * rho_i * rho_i) * t_f(k)
    l_vj(l) = n_mass(k) * (pr_i + n_pr(k)) * t_f(k)
    l_s(l) = n_vol(k) * t_f(k)
  end do
  do a = 1, ndim
    do l = 1, lanes
      l_pg(l, a) = l_pg(l, a) + l_t(l) * drl(k0 + l, a)
      l_ps(l, a) = l_ps(l, a) + l_vj(l) * drl(k0 + l, a)
    end do
  end do
  do b = 1, ndim
    do a = 1, b
      do l = 1, lanes
        l_kgc(l, a + ndim * (b - 1)) = l_kgc(l, a + ndim * (b - 1)) - l_s(l) * drl(k0 + l, a) * drl(k0 + l, b)
      end do
    end do
  end do
end do
do a = 1, ndim
  pg_i(a) = pg_i(a) + sgn(a) * sum(l_pg(:, a))
  ps_i(a) = ps_i(a) + sgn(a) * sum(l_ps(:, a))
end do
do b = 1, ndim
  do a = 1, b
    kgc_i(a + ndim * (b - 1)) = kgc_i(a + ndim * (b - 1)) + sgn2(a + ndim * (b - 1)) * sum(l_kgc(:, a + ndim * (b - 1)))
  end do
end do
!@ finish
do b = 1, ndim - 1
  do a = b + 1, ndim
    kgc_i(a + ndim * (b - 1)) = kgc_i(b + ndim * (a - 1))
  end do
end do
det_i = real(kgc_det(ndim, real(kgc_i, wp)), rk)
wdiff = min(max((det_i - 0.45_rk) / 0.25_rk, 0.0_rk), 1.0_rk)
! the sums above hold the symmetric pressure term (-ps_i): swap the share wdiff of it
acc_i = acc_i + wdiff * (ps_i - real(kgc_solve(ndim, real(kgc_i, wp), real(pg_i, wp)), rk) / rho_i)
