! Body of one specialised wall-velocity routine (sph_boundaries); the including routine
! declares ndim and kernel_kind. Boundary particle i gets the no-slip ghost velocity
! -sum_f v_f W_if / sum_f W_if over fluid neighbours f (Adami et al. 2012, wall at rest);
! fluid particles keep their own velocity.
integer, intent(in) :: n
real(wp), intent(in) :: pos(ndim, n), vel(ndim, n)
integer, intent(in) :: kind(n)
type(grid_t), intent(in) :: g
type(kernel_t), intent(in) :: ker
real(wp), intent(out) :: vel_visc(ndim, n)

integer :: i, j, cell, o2, o3, seg, nseg, seg_lo(2), seg_hi(2), ic(max_dim), jc(max_dim), nb(max_dim)
real(wp) :: seg_shift(2), xi(ndim), dr(ndim), shift(max_dim), r2, r, q, w, f, kq_t, kq_t3, wsum, vsum(ndim)

nb = 0
nb(1:ndim) = 1
!$omp parallel do default(none) schedule(static) shared(n, pos, vel, kind, g, ker, vel_visc, nb) &
!$omp   private(i, j, cell, o2, o3, seg, nseg, seg_lo, seg_hi, seg_shift, &
!$omp           ic, jc, xi, dr, shift, r2, r, q, w, f, kq_t, kq_t3, wsum, vsum)
do i = 1, n
  if (kind(i) == kind_fluid) then
    vel_visc(:, i) = vel(:, i)
    cycle
  end if
  xi = pos(:, i)
  wsum = 0.0_wp
  vsum = 0.0_wp
  include 'sph_neighbour_loop_begin.inc'
        if (kind(j) /= kind_fluid) cycle
        r = sqrt(r2)
        q = r * ker%inv_h
        include 'sph_kernel_eval.inc'
        wsum = wsum + w
        vsum = vsum + w * vel(:, j)
  include 'sph_neighbour_loop_end.inc'
  if (wsum > 0.0_wp) then
    vel_visc(:, i) = -vsum / wsum
  else
    vel_visc(:, i) = 0.0_wp
  end if
end do
!$omp end parallel do
