!> Time integration updates. Both schemes evaluate forces twice per step:
!>   predictor (both):  phi^{n+1/2} = phi^n + dt/2 * dphi^n      (positions move with v + eps v_xsph)
!>   predictor-corrector (Monaghan 1989): phi^{n+1} = phi^n + dt * dphi^{n+1/2}
!>   symplectic (position Verlet, as SPHysics): v^{n+1} = v^n + dt a^{n+1/2},
!>     r^{n+1} = r^n + dt (v^n + v^{n+1}) / 2,
!>     rho^{n+1} = rho^n (2 - eps dt) / (2 + eps dt),  eps = -(drho/rho)^{n+1/2}.
!> Boundary densities follow the same rule on boundary-update steps, clipped at `rho_floor`.
module sph_integrators
  use sph_kinds, only: wp
  use sph_particles, only: particles_t, kind_fluid
  implicit none
  private
  public :: integrator_save_start, integrator_linear_update, integrator_symplectic_final

contains

  !> Stores the start-of-step state.
  subroutine integrator_save_start(p)
    type(particles_t), intent(inout) :: p
    integer :: i
    !$omp parallel do default(none) shared(p) private(i)
    do i = 1, p%n
      p%pos_start(:, i) = p%pos(:, i)
      p%vel_start(:, i) = p%vel(:, i)
      p%rho_start(i) = p%rho(i)
    end do
    !$omp end parallel do
  end subroutine integrator_save_start

  !> phi = phi_start + factor * dphi for fluid (rho, r, v) and, if asked, boundary density.
  subroutine integrator_linear_update(p, factor, xsph_eps, update_boundaries, rho_floor)
    type(particles_t), intent(inout) :: p
    real(wp), intent(in) :: factor, xsph_eps, rho_floor
    logical, intent(in) :: update_boundaries
    integer :: i
    !$omp parallel do default(none) shared(p, factor, xsph_eps, update_boundaries, rho_floor) private(i)
    do i = 1, p%n
      if (p%kind(i) == kind_fluid) then
        p%rho(i) = p%rho_start(i) + factor * p%drho(i)
        p%pos(:, i) = p%pos_start(:, i) + factor * (p%vel(:, i) + xsph_eps * p%xsph(:, i))
        p%vel(:, i) = p%vel_start(:, i) + factor * p%acc(:, i)
      else if (update_boundaries) then
        p%rho(i) = max(p%rho_start(i) + factor * p%drho(i), rho_floor)
      end if
    end do
    !$omp end parallel do
  end subroutine integrator_linear_update

  !> Final update of the symplectic scheme from the mid-step rates.
  subroutine integrator_symplectic_final(p, dt, update_boundaries, rho_floor)
    type(particles_t), intent(inout) :: p
    real(wp), intent(in) :: dt, rho_floor
    logical, intent(in) :: update_boundaries
    real(wp) :: eps
    integer :: i
    !$omp parallel do default(none) shared(p, dt, update_boundaries, rho_floor) private(i, eps)
    do i = 1, p%n
      if (p%kind(i) == kind_fluid) then
        eps = -p%drho(i) / p%rho(i)
        p%rho(i) = p%rho_start(i) * (2.0_wp - eps * dt) / (2.0_wp + eps * dt)
        p%vel(:, i) = p%vel_start(:, i) + dt * p%acc(:, i)
        p%pos(:, i) = p%pos_start(:, i) + 0.5_wp * dt * (p%vel_start(:, i) + p%vel(:, i))
      else if (update_boundaries) then
        eps = -p%drho(i) / p%rho(i)
        p%rho(i) = max(p%rho_start(i) * (2.0_wp - eps * dt) / (2.0_wp + eps * dt), rho_floor)
      end if
    end do
    !$omp end parallel do
  end subroutine integrator_symplectic_final

end module sph_integrators
