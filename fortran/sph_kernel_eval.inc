! Kernel value w = W(q) and f = (1/r) dW/dr at q = r/h, for the kernel `kernel_kind`.
! Included where the kernel must be inlined: sph_kernels (the reference API) and the pair
! loops (sph_forces, sph_density_filter), where kernel_kind is a compile-time constant so
! the select below disappears. Needs real(wp) locals kq_t, kq_t3 and a kernel_t `ker`.
select case (kernel_kind)
case (kernel_wendland)
  ! Wendland C2: W = a (1 - q/2)^4 (2q + 1),  dW/dr / r = -5 a (1 - q/2)^3 / h^2
  kq_t = 1.0_wp - 0.5_wp * q
  kq_t3 = kq_t * kq_t * kq_t
  w = ker%a_w * kq_t3 * kq_t * (2.0_wp * q + 1.0_wp)
  f = -5.0_wp * ker%a_f * kq_t3
case default
  ! cubic spline (Monaghan & Lattanzio 1985); both pieces evaluated and one picked, so that the
  ! pair loops stay branch-free and vectorise (the outer piece's 1/q is not used where q <= 1,
  ! q = 0 included; max() keeps its value finite)
  kq_t = 2.0_wp - q
  w = merge(ker%a_w * (1.0_wp - 1.5_wp * q * q + 0.75_wp * q * q * q), 0.25_wp * ker%a_w * kq_t * kq_t * kq_t, &
            q <= 1.0_wp)
  f = merge(ker%a_f * (-3.0_wp + 2.25_wp * q), -0.75_wp * ker%a_f * kq_t * kq_t / max(q, 1.0_wp), q <= 1.0_wp)
end select
