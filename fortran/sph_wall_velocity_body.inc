! Body of one specialised wall-velocity routine (sph_boundaries); the including routine
! declares ndim and kernel_kind. Boundary particle i gets the no-slip ghost velocity
! -sum_f v_f W_if / sum_f W_if over fluid neighbours f (Adami et al. 2012, wall at rest);
! fluid particles keep their own velocity. A boundary particle lists fluid neighbours only.
integer, intent(in) :: n
real(wp), intent(in) :: pos(ndim, n), vel(ndim, n)
integer, intent(in) :: kind(n)
type(grid_t), intent(in) :: g
type(kernel_t), intent(in) :: ker
real(wp), intent(out) :: vel_visc(ndim, n)

integer :: i, j, k, image, k_lo, k_hi, sa
real(wp) :: xi(ndim), dr(ndim), period(ndim), inv_period(ndim), r2, r, q, w, f, kq_t, kq_t3, wsum, vsum(ndim)
real(wp) :: sgn(ndim), sc
logical :: seam_i

period = g%period(1:ndim)
inv_period = g%inv_period(1:ndim)
sa = max(1, g%sym_axis)
sc = g%sym_coord
!$omp parallel do default(none) schedule(static) shared(n, pos, vel, kind, g, ker, vel_visc, period, inv_period, sa, sc) &
!$omp   private(i, j, k, image, k_lo, k_hi, sgn, xi, dr, r2, r, q, w, f, kq_t, kq_t3, wsum, vsum, seam_i)
do i = 1, n
  if (kind(i) == kind_fluid) then
    vel_visc(:, i) = vel(:, i)
    cycle
  end if
  seam_i = grid_near_seam(g, pos(:, i))
  wsum = 0.0_wp
  vsum = 0.0_wp
  ! normal entries, then (near a symmetry plane) the mirror entries seen from i reflected,
  ! whose velocities are reflected back (sgn)
  do image = 1, merge(2, 1, g%nnb_m(i) > 0)
    xi = pos(:, i)
    sgn = 1.0_wp
    k_lo = 1
    k_hi = g%nnb(i)
    if (image == 2) then
      xi(sa) = 2.0_wp * sc - xi(sa)
      sgn(sa) = -1.0_wp
      k_lo = g%nnb(i) + 1
      k_hi = g%nnb(i) + g%nnb_m(i)
    end if
    do k = k_lo, k_hi
      j = g%nbr(k, i)
      dr = xi - pos(:, j)
      if (seam_i) dr = dr - period * anint(dr * inv_period)
      r2 = sum(dr * dr)
      if (r2 >= ker%support2) cycle
      r = sqrt(r2)
      q = r * ker%inv_h
      include 'sph_kernel_eval.inc'
      wsum = wsum + w
      vsum = vsum + sgn * (w * vel(:, j))
    end do
  end do
  if (wsum > 0.0_wp) then
    vel_visc(:, i) = -vsum / wsum
  else
    vel_visc(:, i) = 0.0_wp
  end if
end do
!$omp end parallel do
