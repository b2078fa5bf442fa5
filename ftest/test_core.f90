!> Pure-Fortran unit checks of core routines that Python cannot reach (run by `meson test`):
!> the kernel-gradient correction's determinant and solve (sph_forces) against a direct inverse,
!> and the MLS filter's first column of A^-1 (sph_mls_filter) against A beta = e1.
program test_core
  use sph_kinds, only: wp
  use sph_forces, only: kgc_det, kgc_solve
  use sph_mls_filter, only: solve_first_column
  use unit_checks, only: check, failures
  implicit none
  real(wp) :: m2(4), m3(9), s2(2), s3(3), x2(2), x3(3), a(4, 4), beta(4), res(4), e1(4), full(4, 4)
  integer :: n
  logical :: singular

  ! 2D: M = [[2, 0.5], [0.5, 1]] (column order), det 1.75; M x = s
  m2 = [2.0_wp, 0.5_wp, 0.5_wp, 1.0_wp]
  s2 = [1.0_wp, -2.0_wp]
  call check('kgc_det 2D', abs(kgc_det(2, m2) - 1.75_wp) < 1.0e-14_wp)
  x2 = kgc_solve(2, m2, s2)
  call check('kgc_solve 2D', maxval(abs([2.0_wp * x2(1) + 0.5_wp * x2(2), 0.5_wp * x2(1) + x2(2)] - s2)) < 1.0e-13_wp)
  ! 3D: a symmetric, diagonally dominant M
  m3 = [1.2_wp, 0.1_wp, -0.2_wp, 0.1_wp, 0.9_wp, 0.05_wp, -0.2_wp, 0.05_wp, 1.1_wp]
  s3 = [0.3_wp, -0.7_wp, 1.1_wp]
  x3 = kgc_solve(3, m3, s3)
  call check('kgc_solve 3D', maxval(abs(matmul(reshape(m3, [3, 3]), x3) - s3)) < 1.0e-13_wp)
  call check('kgc_det 3D', abs(kgc_det(3, m3) - det3(reshape(m3, [3, 3]))) < 1.0e-13_wp)
  ! a nearly singular M (a truncated support) is left uncorrected: x = s
  x2 = kgc_solve(2, [1.0e-3_wp, 0.0_wp, 0.0_wp, 1.0e-3_wp], s2)
  call check('kgc_solve keeps s for det < det_min', maxval(abs(x2 - s2)) == 0.0_wp)
  ! MLS: beta = first column of A^-1 for the moment matrix of order 3 (2D) and 4 (3D)
  full = reshape([4.0_wp, 0.3_wp, -0.2_wp, 0.1_wp, 0.3_wp, 2.0_wp, 0.1_wp, 0.0_wp, &
                  -0.2_wp, 0.1_wp, 3.0_wp, 0.2_wp, 0.1_wp, 0.0_wp, 0.2_wp, 1.5_wp], [4, 4])
  do n = 3, 4
    a = 0.0_wp
    a(1:n, 1:n) = full(1:n, 1:n)
    call solve_first_column(a, n, beta, singular)
    e1 = 0.0_wp
    e1(1) = 1.0_wp
    res(1:n) = matmul(a(1:n, 1:n), beta(1:n)) - e1(1:n)
    call check('MLS solve_first_column', .not. singular .and. maxval(abs(res(1:n))) < 1.0e-13_wp)
  end do
  a = 0.0_wp
  call solve_first_column(a, 3, beta, singular)
  call check('MLS singular matrix detected', singular)
  if (failures > 0) error stop 'core unit checks failed'
  print '(a)', 'all core unit checks passed'

contains


  pure real(wp) function det3(m)
    real(wp), intent(in) :: m(3, 3)
    det3 = m(1, 1) * (m(2, 2) * m(3, 3) - m(2, 3) * m(3, 2)) - m(1, 2) * (m(2, 1) * m(3, 3) - m(2, 3) * m(3, 1)) &
           + m(1, 3) * (m(2, 1) * m(3, 2) - m(2, 2) * m(3, 1))
  end function det3

end program test_core
