!> The resolved stress and the modified SPS's unresolved fraction (physics.sps_resolved_time).
!>
!> The modified SPS's mixing length is a model of the whole Reynolds stress of the mean shear,
!> tau = l_m^2 (dU/dz)^2. Applied to the particles as nu_t = l_m^2 <|S|> it counts twice what the
!> particles resolve: eddies of their own (2D canopy-top roll-ups, 3D turbulence) carry a stress
!> -<u'w'> on top of it, and their strain inflates <|S|> (docs/ensembles.md, docs/turbulence.md).
!> Here both are measured on the fly and the mixing-length eddy viscosity gives way so that
!> modelled + resolved = the mixing length's stress of the mean shear:
!>   phi = clamp((l_m^2 (dU/dz)^2 - tau_r) / tau_m, 0, 1),   nu_t = max(phi l_m^2 <|S|>, (C_s dl)^2 |S|),
!> - tau_r of a bin: -(<u w> - <u><w>) over the fluid particles in it, the bins rows of height dx
!>   (2D: across the periodic length; 3D: in lateral strips of 2 dx), i.e. the resolved
!>   fluctuations about the instantaneous homogeneous-direction mean;
!> - tau_m of a bin: the mean of nu_t,ml (du/dz + dw/dx) that the unscaled closure gives there;
!> - dU/dz of a bin: the central difference of the bins' mean u above and below;
!> - all three followed by every particle as running averages over time_scale (an exponential
!>   average along its path, weight dt / time_scale per force evaluation, started at the first
!>   values), kept per particle in
!>   sps_resolved(1:3, :) so that they travel with the particle order and the checkpoint;
!>   phi of an evaluation comes from the averages of the one before (the SPS stress's one-stage lag).
!> Where nothing is resolved and the strain is the mean shear, phi = 1: the closure as before.
!> The bins' sums are exact fixed-point sums (sph_exact_sum): the same on any thread count and,
!> summed over the ranks of a decomposed run, on any number of ranks.
module sph_resolved_stress
  use sph_kinds, only: wp
  use sph_particles, only: particles_t, kind_fluid
  use sph_transport, only: transport_t
  use sph_exact_sum, only: fixed_kind, to_fixed, from_fixed, exact_sum_reduce
  implicit none
  private
  public :: resolved_t, resolved_setup, resolved_stress_update, unresolved_fraction

  !> bin height in dx, and the lateral strip width (3D) in dx
  real(wp), parameter :: bin_height_dx = 1.0_wp, strip_width_dx = 2.0_wp
  !> the bins' origin lies this fraction of a bin below the domain's edge: particle lattices of
  !> spacing dx / 2 from the edge then never put a row on a bin boundary (where round-off would
  !> split it between two bins)
  real(wp), parameter :: origin_shift = 0.37_wp
  !> sums per bin: count, u, w, u w, tau_m
  integer, parameter :: n_sums = 5

  type resolved_t
    logical :: active = .false.
    integer :: ny = 1, nz = 1
    real(wp) :: y0 = 0.0_wp, z0 = 0.0_wp, inv_dy = 0.0_wp, inv_dz = 0.0_wp
    real(wp), allocatable :: sums(:, :)  !< (n_sums, ny * nz) scratch of one evaluation
    integer(fixed_kind), allocatable :: fixed(:, :)  !< the same sums while they are taken
    real(wp), allocatable :: tau(:, :)   !< (3, ny * nz) the bins' tau_r, tau_m and dU/dz of one evaluation
  end type resolved_t

contains

  !> phi = clamp((tau_target - tau_r) / tau_m, 0, 1): the share of the unscaled modelled stress
  !> tau_m that the target (the mixing length's stress of the mean shear) leaves after the resolved
  !> stress tau_r; 1 where tau_m is not positive (nothing to give way, or no averages yet).
  pure real(wp) function unresolved_fraction(tau_r, tau_m, tau_target) result(phi)
    real(wp), intent(in) :: tau_r, tau_m, tau_target
    phi = 1.0_wp
    if (.not. (tau_m > 0.0_wp)) return
    phi = min(1.0_wp, max(0.0_wp, (tau_target - tau_r) / tau_m))
  end function unresolved_fraction

  !> The bins over the domain: rows of bin_height_dx dx over the vertical, in 3D strips of
  !> strip_width_dx dx across (y); allocated once here, so that the update allocates nothing.
  subroutine resolved_setup(r, dim, dx, domain_min, domain_max, active)
    type(resolved_t), intent(inout) :: r
    integer, intent(in) :: dim
    real(wp), intent(in) :: dx, domain_min(:), domain_max(:)
    logical, intent(in) :: active
    r%active = active
    if (allocated(r%sums)) deallocate(r%sums, r%tau, r%fixed)
    r%ny = 1
    r%nz = 1
    if (active) then
      r%z0 = domain_min(dim) - origin_shift * bin_height_dx * dx
      r%inv_dz = 1.0_wp / (bin_height_dx * dx)
      r%nz = max(1, ceiling((domain_max(dim) - r%z0) * r%inv_dz))
      if (dim == 3) then
        r%y0 = domain_min(2) - origin_shift * strip_width_dx * dx
        r%inv_dy = 1.0_wp / (strip_width_dx * dx)
        r%ny = max(1, ceiling((domain_max(2) - r%y0) * r%inv_dy))
      end if
    end if
    allocate(r%sums(n_sums, r%ny * r%nz), r%tau(3, r%ny * r%nz), r%fixed(n_sums, r%ny * r%nz))
  end subroutine resolved_setup

  !> The bin of a position (clamped to the grid: a splash above the top row joins the top row).
  pure integer function bin_of(r, dim, pos) result(k)
    type(resolved_t), intent(in) :: r
    integer, intent(in) :: dim
    real(wp), intent(in) :: pos(:)
    integer :: iy, iz
    iz = min(r%nz, max(1, 1 + int(floor((pos(dim) - r%z0) * r%inv_dz))))
    iy = 1
    if (dim == 3) iy = min(r%ny, max(1, 1 + int(floor((pos(2) - r%y0) * r%inv_dy))))
    k = iy + r%ny * (iz - 1)
  end function bin_of

  !> After the closure's update (sps_update left the unscaled mixing-length stress tau_m of each
  !> fluid particle in rwork(2n+1:3n)): the bins' tau_r, tau_m and dU/dz of this evaluation, and
  !> each fluid particle's running averages of its bin's values, with weight in (0, 1].
  !> t: the ranks of a decomposed run (the bins' sums are taken over all of them).
  subroutine resolved_stress_update(r, p, weight, t)
    type(resolved_t), intent(inout) :: r
    type(particles_t), intent(inout) :: p
    real(wp), intent(in) :: weight
    type(transport_t), intent(in), optional :: t
    integer :: i, k, d, iy, iz, lo, hi
    real(wp) :: u, w, cnt

    d = p%dim
    r%fixed = 0
    do i = 1, p%n
      if (p%kind(i) /= kind_fluid .or. p%ghost(i) /= 0) cycle
      k = bin_of(r, d, p%pos(:, i))
      u = p%vel(1, i)
      w = p%vel(d, i)
      r%fixed(1, k) = r%fixed(1, k) + to_fixed(1.0_wp)
      r%fixed(2, k) = r%fixed(2, k) + to_fixed(u)
      r%fixed(3, k) = r%fixed(3, k) + to_fixed(w)
      r%fixed(4, k) = r%fixed(4, k) + to_fixed(u * w)
      r%fixed(5, k) = r%fixed(5, k) + to_fixed(p%rwork(2 * p%n + i))
    end do
    if (present(t)) call exact_sum_reduce(t, size(r%fixed), r%fixed)
    r%sums = from_fixed(r%fixed)
    do k = 1, r%ny * r%nz
      cnt = r%sums(1, k)
      r%tau(:, k) = 0.0_wp
      if (cnt < 2.0_wp) cycle
      r%tau(1, k) = -(r%sums(4, k) / cnt - (r%sums(2, k) / cnt) * (r%sums(3, k) / cnt))
      r%tau(2, k) = r%sums(5, k) / cnt
    end do
    ! the mean shear: central differences of the bins' mean u, one-sided at an empty neighbour
    do iz = 1, r%nz
      do iy = 1, r%ny
        k = iy + r%ny * (iz - 1)
        r%tau(3, k) = 0.0_wp
        if (r%sums(1, k) < 2.0_wp) cycle
        lo = k
        hi = k
        if (iz > 1) then
          if (r%sums(1, k - r%ny) >= 2.0_wp) lo = k - r%ny
        end if
        if (iz < r%nz) then
          if (r%sums(1, k + r%ny) >= 2.0_wp) hi = k + r%ny
        end if
        if (hi == lo) cycle
        r%tau(3, k) = (r%sums(2, hi) / r%sums(1, hi) - r%sums(2, lo) / r%sums(1, lo)) &
                      * r%inv_dz / real((hi - lo) / r%ny, wp)
      end do
    end do
    !$omp parallel do default(none) shared(r, p, d, weight) private(i, k)
    do i = 1, p%n
      if (p%kind(i) /= kind_fluid) cycle
      k = bin_of(r, d, p%pos(:, i))
      if (all(p%sps_resolved(:, i) == 0.0_wp)) then
        ! the first values (a run's start, a warm start): an average grown from zero would hold the
        ! target l_m^2 (dU/dz)^2 at w^2 of its value against w of the other two, and the closure
        ! would give way wholly for the first time scale
        p%sps_resolved(:, i) = r%tau(:, k)
      else
        p%sps_resolved(:, i) = p%sps_resolved(:, i) + weight * (r%tau(:, k) - p%sps_resolved(:, i))
      end if
    end do
    !$omp end parallel do
  end subroutine resolved_stress_update

end module sph_resolved_stress
