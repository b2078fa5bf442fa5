! Body of one specialised Shepard filter routine (sph_density_filter); the including routine
! declares ndim and kernel_kind. Fluid particles are filtered over fluid neighbours only.
integer, intent(in) :: n
real(wp), intent(in) :: pos(ndim, n), rho(n), mass(n)
integer, intent(in) :: kind(n)
type(grid_t), intent(in) :: g
type(kernel_t), intent(in) :: ker
real(wp), intent(out) :: rho_new(n)

integer :: i, j, cell, o2, o3, seg, nseg, seg_lo(2), seg_hi(2), ic(max_dim), jc(max_dim), nb(max_dim)
real(wp) :: seg_shift(2), xi(ndim), dr(ndim), shift(max_dim), r2, r, q, w, f, kq_t, kq_t3, num, den

nb = 0
nb(1:ndim) = 1
!$omp parallel do default(none) schedule(static) shared(n, pos, rho, mass, kind, g, ker, rho_new, nb) &
!$omp   private(i, j, cell, o2, o3, seg, nseg, seg_lo, seg_hi, seg_shift, &
!$omp           ic, jc, xi, dr, shift, r2, r, q, w, f, kq_t, kq_t3, num, den)
do i = 1, n
  if (kind(i) /= kind_fluid) then
    rho_new(i) = rho(i)
    cycle
  end if
  xi = pos(:, i)
  num = mass(i) * ker%w0
  den = mass(i) / rho(i) * ker%w0
  include 'sph_neighbour_loop_begin.inc'
        if (kind(j) /= kind_fluid) cycle
        r = sqrt(r2)
        q = r * ker%inv_h
        include 'sph_kernel_eval.inc'
        num = num + mass(j) * w
        den = den + mass(j) / rho(j) * w
  include 'sph_neighbour_loop_end.inc'
  rho_new(i) = num / den
end do
!$omp end parallel do
