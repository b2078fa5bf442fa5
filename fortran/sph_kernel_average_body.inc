! Body of one specialised kernel-average routine (sph_density_filter); the including routine declares
! ndim and kernel_kind. Shepard (kernel-weighted) average of a fluid scalar field over the
! fluid neighbours, self included: out_i = sum_j V_j W_ij f_j / sum_j V_j W_ij, V = m / rho.
integer, intent(in) :: n
real(wp), intent(in) :: pos(ndim, n), rho(n), mass(n), field(n)
integer, intent(in) :: kind(n)
type(grid_t), intent(in) :: g
type(kernel_t), intent(in) :: ker
real(wp), intent(out) :: out(n)

integer :: i, j, k, image, k_lo, k_hi, sa
real(wp) :: xi(ndim), dr(ndim), period(ndim), inv_period(ndim), r2, r, q, w, f, kq_t, kq_t3, num, den, sc, vw
logical :: seam_i

period = g%period(1:ndim)
inv_period = g%inv_period(1:ndim)
sa = max(1, g%sym_axis)
sc = g%sym_coord
!$omp parallel do default(none) schedule(static) shared(n, pos, rho, mass, field, kind, g, ker, out, period, &
!$omp   inv_period, sa, sc) private(i, j, k, image, k_lo, k_hi, xi, dr, r2, r, q, w, f, kq_t, kq_t3, num, den, vw, seam_i)
do i = 1, n
  if (kind(i) /= kind_fluid) then
    out(i) = field(i)
    cycle
  end if
  seam_i = grid_near_seam(g, pos(:, i))
  vw = mass(i) / rho(i) * ker%w0
  num = vw * field(i)
  den = vw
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
      vw = mass(j) / rho(j) * w
      num = num + vw * field(j)
      den = den + vw
    end do
  end do
  out(i) = num / den
end do
!$omp end parallel do
