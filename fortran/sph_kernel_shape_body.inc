! Body of the reference kernel evaluation (sph_kernels), specialised per kernel_kind: W and
! F = (1/r) dW/dr at q = r/h inside the support.
integer, parameter :: kk = wp   ! the real kind of the inlined kernel (sph_kernel_eval.inc)
type(kernel_t), intent(in) :: ker
real(wp), intent(in) :: q
real(wp), intent(out) :: w, f
real(wp) :: kq_t, kq_t3
include 'sph_kernel_eval.inc'
