!> Tait equation of state for weakly compressible water (Monaghan 1994; Batchelor 1967):
!>   P = B ((rho/rho0)^7 - 1),  B = c0^2 rho0 / 7,  c = c0 (rho/rho0)^3.
module sph_eos
  use sph_kinds, only: wp
  use sph_particles, only: particles_t
  implicit none
  private
  public :: eos_t, eos_init, eos_update

  !> Constants of the Tait equation (gamma fixed at 7 for water).
  type eos_t
    real(wp) :: rho0 = 1000.0_wp
    real(wp) :: c0 = 0.0_wp
    real(wp) :: b = 0.0_wp
  end type eos_t

contains

  !> Sets B from the reference density and speed of sound.
  subroutine eos_init(eos, rho0, c0)
    type(eos_t), intent(out) :: eos
    real(wp), intent(in) :: rho0, c0
    eos%rho0 = rho0
    eos%c0 = c0
    eos%b = c0 * c0 * rho0 / 7.0_wp
  end subroutine eos_init

  !> Pressure, sound speed and P/rho^2 of every particle from its density.
  subroutine eos_update(eos, p)
    type(eos_t), intent(in) :: eos
    type(particles_t), intent(inout) :: p
    real(wp) :: x, x2, x3
    integer :: i

    !$omp parallel do default(none) schedule(static) shared(eos, p) private(i, x, x2, x3)
    do i = 1, p%n
      x = p%rho(i) / eos%rho0
      x2 = x * x
      x3 = x2 * x
      p%press(i) = eos%b * (x3 * x3 * x - 1.0_wp)
      p%sound(i) = eos%c0 * x3
      p%p_over_rho2(i) = p%press(i) / (p%rho(i) * p%rho(i))
    end do
    !$omp end parallel do
  end subroutine eos_update

end module sph_eos
