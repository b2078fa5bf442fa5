!> Pure-Fortran check of kernel normalisation (run by `meson test`).
program test_kernels
  use sph_kinds, only: wp, pi, errmsg_len
  use sph_options, only: kernel_cubic, kernel_wendland
  use sph_kernels, only: kernel_t, kernel_init, kernel_eval
  implicit none
  type(kernel_t) :: ker
  integer :: kinds(2), dims(2), a, b, k, ierr
  character(len=errmsg_len) :: msg
  real(wp) :: h, dr, r, w, f, total
  integer, parameter :: nr = 200000

  kinds = [kernel_cubic, kernel_wendland]
  dims = [2, 3]
  h = 0.7_wp
  do a = 1, 2
    do b = 1, 2
      call kernel_init(ker, kinds(a), dims(b), h, ierr, msg)
      if (ierr /= 0) error stop 'kernel_init failed'
      dr = 2.0_wp * h / nr
      total = 0.0_wp
      do k = 1, nr   ! midpoint rule in radius
        r = (k - 0.5_wp) * dr
        call kernel_eval(ker, r, w, f)
        if (dims(b) == 2) then
          total = total + 2.0_wp * pi * r * w * dr
        else
          total = total + 4.0_wp * pi * r * r * w * dr
        end if
      end do
      print '(a,i0,a,i0,a,es12.4)', 'kernel ', kinds(a), ' dim ', dims(b), ' |integral - 1| = ', abs(total - 1.0_wp)
      if (abs(total - 1.0_wp) > 1.0e-8_wp) error stop 'kernel not normalised'
    end do
  end do
end program test_kernels
