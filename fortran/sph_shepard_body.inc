! Body of one specialised Shepard filter routine (sph_density_filter); the including routine
! declares ndim and kernel_kind. Fluid particles are filtered over fluid neighbours only,
! taken from the neighbour list (sph_neighbours).
integer, intent(in) :: n
real(wp), intent(in) :: pos(ndim, n), rho(n), mass(n)
integer, intent(in) :: kind(n)
type(grid_t), intent(in) :: g
type(kernel_t), intent(in) :: ker
real(wp), intent(out) :: rho_new(n)

integer :: i, j, k, image, k_lo, k_hi, sa
real(wp) :: xi(ndim), dr(ndim), period(ndim), inv_period(ndim), r2, r, q, w, f, kq_t, kq_t3, num, den, sc
logical :: seam_i

period = g%period(1:ndim)
inv_period = g%inv_period(1:ndim)
sa = max(1, g%sym_axis)
sc = g%sym_coord
!$omp parallel do default(none) schedule(static) shared(n, pos, rho, mass, kind, g, ker, rho_new, period, inv_period, sa, sc) &
!$omp   private(i, j, k, image, k_lo, k_hi, xi, dr, r2, r, q, w, f, kq_t, kq_t3, num, den, seam_i)
do i = 1, n
  if (kind(i) /= kind_fluid) then
    rho_new(i) = rho(i)
    cycle
  end if
  seam_i = grid_near_seam(g, pos(:, i))
  num = mass(i) * ker%w0
  den = mass(i) / rho(i) * ker%w0
  ! normal entries, then (near a symmetry plane) the mirror entries seen from i reflected
  do image = 1, merge(2, 1, g%nnb_m(i) > 0)
    xi = pos(:, i)
    k_lo = 1
    k_hi = g%nnb(i)
    if (image == 2) then
      xi(sa) = 2.0_wp * sc - xi(sa)
      k_lo = g%nnb(i) + 1
      k_hi = g%nnb(i) + g%nnb_m(i)
    end if
    do k = k_lo, k_hi
      j = g%nbr(k, i)
      if (kind(j) /= kind_fluid) cycle
      dr = xi - pos(:, j)
      if (seam_i) dr = dr - period * anint(dr * inv_period)
      r2 = sum(dr * dr)
      if (r2 >= ker%support2) cycle
      r = sqrt(r2)
      q = r * ker%inv_h
      include 'sph_kernel_eval.inc'
      num = num + mass(j) * w
      den = den + mass(j) / rho(j) * w
    end do
  end do
  rho_new(i) = num / den
end do
!$omp end parallel do
