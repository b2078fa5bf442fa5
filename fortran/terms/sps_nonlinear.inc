! The quadratic SPS stress of the eddy-viscosity form (sph_turbulence, physics.sps_nonlinear), a
! tensor in the stress form's pair term:
!   dv_i/dt = + sum_j m_j (tau_i/rho_i^2 + tau_j/rho_j^2) . grad_i W_ij,  tau = sps_nl
! (i's stress seen from the image: sgn2).
! reads: sgn2, n_mass, t_f, drl
! adds: t_acc
!@ locals
real(rk) :: nl_i(ndim * ndim), stress_nl(ndim)
!@ image
nl_i = real(sps_nl(:, i), rk) * sgn2
!@ slots
do k = 1, m
  j = jl(k)
  do a = 1, ndim
    stress_nl(a) = 0.0_rk
    do b = 1, ndim
      stress_nl(a) = stress_nl(a) + (nl_i(a + ndim * (b - 1)) + real(sps_nl(a + ndim * (b - 1), j), rk)) &
                                    * (t_f(k) * drl(k, b))
    end do
  end do
  do a = 1, ndim
    t_acc(k, a) = t_acc(k, a) - n_mass(k) * stress_nl(a)
  end do
end do
