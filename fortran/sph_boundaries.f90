!> Dynamic boundary particles (Dalrymple & Knio 2001; Crespo et al. 2007) and domain limits.
!>
!> Boundary particles obey continuity and the equation of state but never move. Their
!> density is integrated only on every `interval`-th step (upstream SPHysics' ndt_DBCPerform)
!> and, optionally, clipped from below at rho0 so walls never suck fluid in.
module sph_boundaries
  use sph_kinds, only: wp, max_dim
  use sph_particles, only: particles_t
  implicit none
  private
  public :: boundary_update_due, domain_wrap_periodic

contains

  !> True when step number `step` (1-based, the step being taken) updates boundary densities.
  pure logical function boundary_update_due(step, interval)
    integer, intent(in) :: step, interval
    boundary_update_due = mod(step, interval) == 0
  end function boundary_update_due

  !> Moves particles back into [domain_min, domain_max) along periodic axes.
  subroutine domain_wrap_periodic(p, periodic, domain_min, domain_max)
    type(particles_t), intent(inout) :: p
    integer, intent(in) :: periodic(max_dim)
    real(wp), intent(in) :: domain_min(max_dim), domain_max(max_dim)
    integer :: i, d
    real(wp) :: period
    do d = 1, p%dim
      if (periodic(d) == 0) cycle
      period = domain_max(d) - domain_min(d)
      do i = 1, p%n
        if (p%pos(d, i) < domain_min(d) .or. p%pos(d, i) >= domain_max(d)) then
          p%pos(d, i) = p%pos(d, i) - period * floor((p%pos(d, i) - domain_min(d)) / period)
          ! guard the round-off case pos = domain_max after the shift
          if (p%pos(d, i) >= domain_max(d)) p%pos(d, i) = domain_min(d)
        end if
      end do
    end do
  end subroutine domain_wrap_periodic

end module sph_boundaries
