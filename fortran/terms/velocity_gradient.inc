! The velocity gradient that the SPS closures read (sph_turbulence), with the velocity the
! viscous terms see (the wall's ghost velocity):
!   d u_a / d x_b (i) = sum_j V_j (u_j - u_i)_a d_b W_ij
! The lanes sum V_j (u_i - u_j)_a d_b W; the sign, -sgn2, is applied to the sums. With shifting
! over a fluid-first list (shifting.inc: split_grad) the shifting's fluid velocity gradient is a
! partial sum of this one, its first m_f slots: it is taken here (shifting's l_gu and grad_u).
! reads: n_vol, n_vvisc, n_fluid, vi, t_f, drl, sgn2
! adds: vel_grad (grad_i)
!@ locals
real(rk) :: grad_i(ndim * ndim), l_grad(lanes, ndim * ndim)
! kb: the first lane group that may hold a wall slot
integer :: kb
!@ start
grad_i = 0.0_rk
!@ sums
l_grad = 0.0_rk
kb = -1
if (split_grad) then
  ! the fluid slots come first (1..m_f): the lane sums before group kb are the fluid's
  ! alone, the shifting's gradient (l_gu, taken there; group kb's fluid slots are added below)
  kb = lanes * (m_f / lanes)
else
  l_grad(1, :) = -sgn2 * grad_i
end if
!GCC$ novector
do k0 = 0, mp - lanes, lanes
  if (k0 == kb) l_gu = l_grad
  do b = 1, ndim
    do l = 1, lanes
      l_gw(l, 1) = t_f(k0 + l) * drl(k0 + l, b)
    end do
    do a = 1, ndim
      do l = 1, lanes
        l_grad(l, a + ndim * (b - 1)) = l_grad(l, a + ndim * (b - 1)) &
                                        + n_vol(k0 + l) * (vi(a) - n_vvisc(k0 + l, a)) * l_gw(l, 1)
      end do
    end do
  end do
end do
if (split_grad) then
  if (kb == mp) then
    ! every slot is fluid
    l_gu = l_grad
  else
    ! the fluid slots of group kb (a wall or padding slot adds exactly zero)
    k0 = kb
    do b = 1, ndim
      do l = 1, lanes
        l_gw(l, 1) = t_f(k0 + l) * drl(k0 + l, b)
      end do
      do a = 1, ndim
        do l = 1, lanes
          l_gu(l, a + ndim * (b - 1)) = l_gu(l, a + ndim * (b - 1)) + n_fluid(k0 + l) &
            * (n_vol(k0 + l) * (vi(a) - n_vvisc(k0 + l, a)) * l_gw(l, 1))
        end do
      end do
    end do
  end if
  do b = 1, ndim
    do a = 1, ndim
      k = a + ndim * (b - 1)
      grad_i(k) = grad_i(k) - sgn2(k) * sum(l_grad(:, k))
      grad_u(a, b) = grad_u(a, b) - sgn2(k) * sum(l_gu(:, k))
    end do
  end do
else
  do a = 1, ndim * ndim
    grad_i(a) = -sgn2(a) * sum(l_grad(:, a))
  end do
end if
!@ store
vel_grad(:, i) = grad_i
