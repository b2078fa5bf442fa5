! The SPS stress in stress form (upstream SPHysics' ivisc = 3; sph_turbulence), the eddy
! viscosity acting through the stress alone:
!   dv_i/dt = + sum_j m_j (tau_i/rho_i^2 + tau_j/rho_j^2) . grad_i W_ij
! (sps_tau holds tau/rho^2, column major; i's stress is seen from the image: sgn2).
! reads: sgn2, n_mass, gradw
! adds: t_acc
!@ locals
real(rk) :: tau_i(ndim * ndim), stress(ndim)
!@ image
tau_i = sps_tau(:, i) * sgn2
!@ pair
j = jl(k)
do a = 1, ndim
  stress(a) = 0.0_rk
  do b = 1, ndim
    stress(a) = stress(a) + (tau_i(a + ndim * (b - 1)) + sps_tau(a + ndim * (b - 1), j)) * gradw(b)
  end do
end do
do a = 1, ndim
  t_acc(k, a) = t_acc(k, a) - n_mass(k) * stress(a)
end do
