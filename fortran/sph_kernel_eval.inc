! Kernel value w = W(q) and f = (1/r) dW/dr at q = r/h, for the kernel `kernel_kind`.
! Included where the kernel must be inlined: sph_kernels (the reference API) and the pair
! loops (sph_forces, sph_density_filter), where kernel_kind is a compile-time constant so
! the select below disappears. Needs the real kind kk of q, w, f (wp, or the pair loops' kind),
! locals kq_t, kq_t3 of that kind and a kernel_t `ker`. Every kernel has its case and there is no
! case default: the generator refuses a select over an axis that misses one of its values, so a
! new kernel without its case here stops the build, by name.
select case (kernel_kind)
case (kernel_wendland)
  ! Wendland C2: W = a (1 - q/2)^4 (2q + 1),  dW/dr / r = -5 a (1 - q/2)^3 / h^2
  kq_t = 1.0_kk - 0.5_kk * q
  kq_t3 = kq_t * kq_t * kq_t
  w = real(ker%a_w, kk) * kq_t3 * kq_t * (2.0_kk * q + 1.0_kk)
  f = -5.0_kk * real(ker%a_f, kk) * kq_t3
case (kernel_cubic)
  ! cubic spline (Monaghan & Lattanzio 1985); both pieces evaluated and one picked, so that the
  ! pair loops stay branch-free and vectorise (the outer piece's 1/q is not used where q <= 1,
  ! q = 0 included; max() keeps its value finite)
  kq_t = 2.0_kk - q
  w = merge(real(ker%a_w, kk) * (1.0_kk - 1.5_kk * q * q + 0.75_kk * q * q * q), 0.25_kk * real(ker%a_w, kk) * kq_t * kq_t * kq_t, &
            q <= 1.0_kk)
  f = merge(real(ker%a_f, kk) * (-3.0_kk + 2.25_kk * q), -0.75_kk * real(ker%a_f, kk) * kq_t * kq_t / max(q, 1.0_kk), q <= 1.0_kk)
end select
