!> Dynamic boundary particles (Dalrymple & Knio 2001; Crespo et al. 2007) and domain limits.
!>
!> Boundary particles obey continuity and the equation of state but never move. Their
!> density is integrated only on every `interval`-th step (upstream SPHysics' ndt_DBCPerform)
!> and, optionally, clipped from below at rho0 so walls never suck fluid in.
!> With the no-slip option, viscous terms see each wall particle moving at minus the
!> kernel average of the nearby fluid velocity (Adami, Hu & Adams 2012), which puts the
!> zero-velocity point at the wall surface; plain DBC (wall particles at rest) lets the
!> fluid slip by about half a particle spacing.
module sph_boundaries
  use sph_kinds, only: wp, max_dim
  use sph_options, only: kernel_cubic, kernel_wendland
  use sph_particles, only: particles_t, kind_fluid
  use sph_kernels, only: kernel_t
  use sph_neighbours, only: grid_t, grid_near_seam, grid_seam_pair_kept
  implicit none
  private
  public :: boundary_update_due, domain_wrap, boundary_wall_velocity, boundary_side_wall_slip

  interface
    !> The walls' ghost velocity, specialised per dimension and kernel (generated from
    !> sph_wall_velocity_body.inc: sph_boundaries_specialised.f90); ierr = 1 where none is.
    module subroutine wall_velocity_dispatch(p, g, ker, ierr)
      type(particles_t), intent(inout) :: p
      type(grid_t), intent(in) :: g
      type(kernel_t), intent(in) :: ker
      integer, intent(out) :: ierr
    end subroutine wall_velocity_dispatch
  end interface

contains

  !> True when step number `step` (1-based, the step being taken) updates boundary densities.
  pure logical function boundary_update_due(step, interval)
    integer, intent(in) :: step, interval
    boundary_update_due = mod(step, interval) == 0
  end function boundary_update_due

  !> Keeps particles in the domain: wraps them into [domain_min, domain_max) along periodic
  !> axes, and reflects a fluid particle that crossed the symmetry plane (position and
  !> normal velocity), as its mirror image would have entered.
  subroutine domain_wrap(p, periodic, domain_min, domain_max, symmetry_axis)
    type(particles_t), intent(inout) :: p
    integer, intent(in) :: periodic(max_dim), symmetry_axis
    real(wp), intent(in) :: domain_min(max_dim), domain_max(max_dim)
    integer :: i, d
    real(wp) :: period, plane
    do d = 1, p%dim
      if (periodic(d) == 0) cycle
      period = domain_max(d) - domain_min(d)
      !$omp parallel do default(none) shared(p, d, domain_min, domain_max, period) private(i)
      do i = 1, p%n
        if (p%pos(d, i) < domain_min(d) .or. p%pos(d, i) >= domain_max(d)) then
          p%pos(d, i) = p%pos(d, i) - period * floor((p%pos(d, i) - domain_min(d)) / period)
          ! guard the round-off case pos = domain_max after the shift
          if (p%pos(d, i) >= domain_max(d)) p%pos(d, i) = domain_min(d)
        end if
      end do
      !$omp end parallel do
    end do
    if (symmetry_axis > 0) then
      d = symmetry_axis
      plane = domain_max(d)
      !$omp parallel do default(none) shared(p, d, plane) private(i)
      do i = 1, p%n
        if (p%kind(i) == kind_fluid .and. p%pos(d, i) > plane) then
          p%pos(d, i) = 2.0_wp * plane - p%pos(d, i)
          p%vel(d, i) = -p%vel(d, i)
        end if
      end do
      !$omp end parallel do
    end if
  end subroutine domain_wrap

  !> vel_visc: fluid velocity for fluid particles; for walls the no-slip ghost velocity
  !> (no_slip = .true.) or zero (plain dynamic boundary).
  !> ierr = 1: no routine is specialised for this dimension and kernel.
  subroutine boundary_wall_velocity(p, g, ker, no_slip, ierr)
    type(particles_t), intent(inout) :: p
    type(grid_t), intent(in) :: g
    type(kernel_t), intent(in) :: ker
    logical, intent(in) :: no_slip
    integer, intent(out) :: ierr
    integer :: i

    ierr = 0
    if (.not. no_slip) then
      do i = 1, p%n
        if (p%kind(i) == kind_fluid) then
          p%vel_visc(:, i) = p%vel(:, i)
        else
          p%vel_visc(:, i) = 0.0_wp
        end if
      end do
      return
    end if
    call wall_velocity_dispatch(p, g, ker, ierr)
  end subroutine boundary_wall_velocity

  !> Free-slip side walls (3D): the wall particles beyond the faces y = y_face(1), y_face(2) and
  !> above the floor z = 0 mirror the fluid's tangential velocity (x, z) instead of reversing it,
  !> so the viscous terms see no wall shear there; the normal component stays reversed. A
  !> hydraulically smooth glass wall then acts only through the side-wall friction law
  !> (sph_roughness, wall_drag_cd: tau_w = 0.5 rho C u^2), a wall function where the particle
  !> spacing cannot resolve the viscous wall layer.
  subroutine boundary_side_wall_slip(p, y_face)
    type(particles_t), intent(inout) :: p
    real(wp), intent(in) :: y_face(2)
    integer :: i
    if (p%dim /= 3) return
    !$omp parallel do default(none) shared(p, y_face) private(i)
    do i = 1, p%n
      if (p%kind(i) == kind_fluid .or. p%pos(3, i) < 0.0_wp) cycle
      if (p%pos(2, i) < y_face(1) .or. p%pos(2, i) > y_face(2)) then
        p%vel_visc(1, i) = -p%vel_visc(1, i)
        p%vel_visc(3, i) = -p%vel_visc(3, i)
      end if
    end do
    !$omp end parallel do
  end subroutine boundary_side_wall_slip

end module sph_boundaries
