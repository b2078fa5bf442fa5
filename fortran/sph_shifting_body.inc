! Body of one specialised particle-shifting routine (sph_shifting); the including routine declares
! the compile-time constants ndim and kernel_kind. Gather form: particle i sums over its listed
! neighbours and writes only its own column of `out` (shift, velocity and density corrections).
integer, intent(in) :: n
real(wp), intent(in) :: pos(ndim, n), vel(ndim, n), rho(n), mass(n), dt, coefficient, dx, speed
integer, intent(in) :: kind(n)
type(grid_t), intent(in) :: g
type(kernel_t), intent(in) :: ker
real(wp), intent(out) :: out(2 * ndim + 1, n)

integer :: i, j, k, image, k_lo, k_hi, sa, a, b
real(wp) :: xi(ndim), vi(ndim), dr(ndim), gradw(ndim), period(ndim), inv_period(ndim), sgn(ndim)
real(wp) :: grad_c(ndim), grad_n(ndim), grad_u(ndim, ndim), grad_rho(ndim), shift(ndim), nrm(ndim)
real(wp) :: r2, r, q, w, f, kq_t, kq_t3, vj, div_r, w_dx, clump, diff, len_n, len_s, max_shift, sc
real(wp) :: surface_div
logical :: seam_i

period = g%period(1:ndim)
inv_period = g%inv_period(1:ndim)
sa = max(1, g%sym_axis)
sc = g%sym_coord
! W at the particle spacing, the scale of the anti-clumping term (Lind et al. 2012)
q = dx * ker%inv_h
include 'sph_kernel_eval.inc'
w_dx = w
! the divergence of position is dim inside the fluid and about dim/2 on a free surface
surface_div = real(ndim, wp) - 0.5_wp
! a safeguard well inside the Verlet skin (0.2 h): the shift is a small correction per step
max_shift = 0.05_wp * ker%h
!$omp parallel do default(none) schedule(static) shared(n, pos, vel, rho, mass, kind, g, ker, out, period, &
!$omp   inv_period, sa, sc, dt, coefficient, w_dx, surface_div, max_shift, speed) &
!$omp   private(i, j, k, a, b, image, k_lo, k_hi, xi, vi, dr, gradw, sgn, grad_c, grad_n, grad_u, grad_rho, shift, &
!$omp           nrm, r2, r, q, w, f, kq_t, kq_t3, vj, div_r, clump, diff, len_n, len_s, seam_i)
do i = 1, n
  out(:, i) = 0.0_wp
  if (kind(i) /= kind_fluid) cycle
  seam_i = grid_near_seam(g, pos(:, i))
  grad_c = 0.0_wp
  grad_n = 0.0_wp
  grad_u = 0.0_wp
  grad_rho = 0.0_wp
  div_r = 0.0_wp
  do image = 1, merge(2, 1, g%nnb_m(i) > 0)
    xi = pos(:, i)
    vi = vel(:, i)
    sgn = 1.0_wp
    k_lo = 1
    k_hi = g%nnb(i)
    if (image == 2) then
      xi(sa) = 2.0_wp * sc - xi(sa)
      vi(sa) = -vi(sa)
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
      ! vectors of a mirror image are reflected back into i's frame (sgn)
      gradw = sgn * (f * dr)
      vj = mass(j) / rho(j)
      ! walls count in the concentration, so fluid is not shifted into them
      clump = 1.0_wp + 0.2_wp * (w / w_dx)**4
      grad_c = grad_c + (vj * clump) * gradw
      grad_n = grad_n + vj * gradw
      div_r = div_r - vj * f * r2
      if (kind(j) /= kind_fluid) cycle
      ! first-order Taylor corrections of the shifted particle: gradients over the fluid
      do b = 1, ndim
        do a = 1, ndim
          grad_u(a, b) = grad_u(a, b) + vj * sgn(a) * (vel(a, j) - vi(a)) * gradw(b)
        end do
      end do
      grad_rho = grad_rho + vj * (rho(j) - rho(i)) * gradw
    end do
  end do
  ! dr = -D grad C with D = A h U dt (Skillen et al. 2013), U the largest fluid speed (Xu et al.
  ! 2009) rather than the particle's own: the slow fluid in a drag layer is sheared and disordered
  ! by the fast flow above, and a local |u| would leave it unshifted (measured: the lattice then
  ! breaks up in the drag layer first)
  diff = coefficient * ker%h * speed * dt
  shift = -diff * grad_c
  if (div_r < surface_div) then
    ! free surface: keep only the tangential part, so particles are not pushed out of the fluid;
    ! the normal points out of the fluid, against the plain concentration gradient
    len_n = sqrt(sum(grad_n * grad_n))
    if (len_n > 0.0_wp) then
      nrm = -grad_n / len_n
      shift = shift - sum(shift * nrm) * nrm
    end if
  end if
  len_s = sqrt(sum(shift * shift))
  if (len_s > max_shift) shift = shift * (max_shift / len_s)
  out(1:ndim, i) = shift
  do a = 1, ndim
    out(ndim + a, i) = sum(grad_u(a, :) * shift)
  end do
  out(2 * ndim + 1, i) = sum(grad_rho * shift)
end do
!$omp end parallel do
