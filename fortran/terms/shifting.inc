! Particle shifting sums (sph_shifting; Lind et al. 2012, Skillen et al. 2013):
!   grad C_i = sum_j V_j (1 + 0.2 (W_ij / W(dx))^4) grad_i W_ij   (walls count: no shift into them)
!   grad N_i = sum_j V_j grad_i W_ij,  div r_i = -sum_j V_j f r^2   (the free-surface test)
!   grad u_i, grad rho_i = sum_j V_j (u_j - u_i), (rho_j - rho_i) grad_i W_ij  (fluid j only)
! and from them, once per particle, the shift dr = -D grad C (its tangential part on a free
! surface, at most max_shift) and the first-order corrections grad u . dr, grad rho . dr.
! A mirror image's vectors are reflected back (sgn). split_grad: over a fluid-first list the
! fluid velocity gradient is a partial sum of the SPS one (velocity_gradient.inc takes it).
! reads: n_vol, n_fluid, n_rho, n_vel, rho_i, vi, t_w, t_f, r2l, drl, sgn
! writes: shift_out
!@ shared
logical :: split_grad
!@ locals
real(rk) :: grad_c(ndim), grad_n(ndim), grad_u(ndim, ndim), grad_rho(ndim), div_r
real(rk) :: shift(ndim), nrm(ndim), len_n, len_s
real(rk) :: l_gc(lanes, ndim), l_gn(lanes, ndim), l_div(lanes), l_gu(lanes, ndim * ndim), l_grho(lanes, ndim)
!@ setup
split_grad = on_shifting .and. with_velocity_gradient .and. g%fluid_first
!@ start
grad_c = 0.0_rk
grad_n = 0.0_rk
grad_u = 0.0_rk
grad_rho = 0.0_rk
div_r = 0.0_rk
!@ sums
l_gc = 0.0_rk
l_gn = 0.0_rk
l_div = 0.0_rk
l_grho = 0.0_rk
l_gc(1, :) = sgn * grad_c
l_gn(1, :) = sgn * grad_n
l_div(1) = div_r
l_grho(1, :) = sgn * grad_rho
!GCC$ novector
do k0 = 0, mp - lanes, lanes
  do l = 1, lanes
    k = k0 + l
    ! clump (the anti-clumping factor) times V_j, and V_j for the fluid only
    l_t(l) = n_vol(k) * (1.0_rk + 0.2_rk * (t_w(k) * real(prm%shift%inv_w_dx, rk))**4)
    l_vj(l) = n_vol(k) * n_fluid(k)
    l_div(l) = l_div(l) - n_vol(k) * t_f(k) * r2l(k)
  end do
  do a = 1, ndim
    do l = 1, lanes
      l_gw(l, a) = t_f(k0 + l) * drl(k0 + l, a)
      l_gc(l, a) = l_gc(l, a) + l_t(l) * l_gw(l, a)
      l_gn(l, a) = l_gn(l, a) + n_vol(k0 + l) * l_gw(l, a)
      l_grho(l, a) = l_grho(l, a) + l_vj(l) * (n_rho(k0 + l) - rho_i) * l_gw(l, a)
    end do
  end do
end do
div_r = sum(l_div(:))
do a = 1, ndim
  grad_c(a) = sgn(a) * sum(l_gc(:, a))
  grad_n(a) = sgn(a) * sum(l_gn(:, a))
  grad_rho(a) = sgn(a) * sum(l_grho(:, a))
end do
if (.not. split_grad) then
  ! the fluid's velocity gradient (with the SPS gradient over a fluid-first list it was
  ! taken there, as a partial sum)
  l_gu = 0.0_rk
  do b = 1, ndim
    l_gu(1, 1 + ndim * (b - 1):ndim * b) = grad_u(:, b)
  end do
  !GCC$ novector
  do k0 = 0, mp - lanes, lanes
    do l = 1, lanes
      l_vj(l) = n_vol(k0 + l) * n_fluid(k0 + l)
    end do
    do b = 1, ndim
      do l = 1, lanes
        l_gw(l, b) = sgn(b) * (t_f(k0 + l) * drl(k0 + l, b))
      end do
    end do
    do b = 1, ndim
      do a = 1, ndim
        do l = 1, lanes
          l_gu(l, a + ndim * (b - 1)) = l_gu(l, a + ndim * (b - 1)) &
                                        + l_vj(l) * sgn(a) * (n_vel(k0 + l, a) - vi(a)) * l_gw(l, b)
        end do
      end do
    end do
  end do
  do b = 1, ndim
    do a = 1, ndim
      k = a + ndim * (b - 1)
      grad_u(a, b) = sum(l_gu(:, k))
    end do
  end do
end if
!@ finish
! shift = -D grad C; on a free surface only its tangential part, so particles are not pushed
! out of the fluid (the normal points out of the fluid, against the plain gradient)
shift = -real(prm%shift%diffusion, rk) * grad_c
if (div_r < real(prm%shift%surface_div, rk)) then
  len_n = sqrt(sum(grad_n * grad_n))
  if (len_n > 0.0_rk) then
    nrm = -grad_n / len_n
    shift = shift - sum(shift * nrm) * nrm
  end if
end if
len_s = sqrt(sum(shift * shift))
if (len_s > real(prm%shift%max_shift, rk)) shift = shift * (real(prm%shift%max_shift, rk) / len_s)
shift_out(1:ndim, i) = shift
do a = 1, ndim
  shift_out(ndim + a, i) = sum(grad_u(a, :) * shift)
end do
shift_out(2 * ndim + 1, i) = sum(grad_rho * shift)
!@ finish_boundary
shift_out(:, i) = 0.0_rk
