!> Variable time step (Monaghan & Kos 1999), with a viscous limit for laminar viscosity:
!>   dt_f  = sqrt(h / max_i |a_i|)                  (force, gravity included)
!>   dt_cv = h / (max_i c_i + h max_ij r.v/(r^2+eta^2))   (sound speed and viscous diffusion)
!>   dt    = min(cfl min(dt_f, dt_cv), 0.125 h^2 / nu0)
module sph_timestep
  use sph_kinds, only: wp
  use sph_particles, only: particles_t, kind_fluid
  use sph_transport, only: transport_t, transport_max
  implicit none
  private
  public :: timestep_limit, explicit_viscous_number

  !> the largest nu dt / h^2 of an explicit viscous step
  real(wp), parameter :: explicit_viscous_number = 0.125_wp

contains

  !> The stable time step for the current rates of the fluid particles.
  !> viscous_number: the largest nu dt / h^2 (default explicit_viscous_number; a leap-frog step
  !> needs less, sph_solver).
  !> t: the ranks of a decomposed run (the maxima are taken over all of them).
  function timestep_limit(p, h, cfl, nu0, viscous_number, t) result(dt)
    type(particles_t), intent(in) :: p
    real(wp), intent(in) :: h, cfl, nu0
    real(wp), intent(in), optional :: viscous_number
    type(transport_t), intent(in), optional :: t
    real(wp) :: dt
    real(wp) :: acc_max2, c_max, visc_max, dt_f, dt_cv, vn, maxima(3)
    integer :: i

    acc_max2 = 0.0_wp
    c_max = 0.0_wp
    visc_max = 0.0_wp
    !$omp parallel do default(none) shared(p) private(i) reduction(max: acc_max2, c_max, visc_max)
    do i = 1, p%n
      if (p%kind(i) /= kind_fluid .or. p%ghost(i) /= 0) cycle
      acc_max2 = max(acc_max2, sum(p%acc(:, i)**2))
      c_max = max(c_max, p%sound(i))
      visc_max = max(visc_max, p%visc_rate(i))
    end do
    !$omp end parallel do
    if (present(t)) then
      maxima = [acc_max2, c_max, visc_max]
      call transport_max(t, maxima)
      acc_max2 = maxima(1); c_max = maxima(2); visc_max = maxima(3)
    end if
    dt_f = huge(1.0_wp)
    if (acc_max2 > 0.0_wp) dt_f = sqrt(h / sqrt(acc_max2))
    dt_cv = h / (c_max + h * visc_max)
    dt = cfl * min(dt_f, dt_cv)
    vn = explicit_viscous_number
    if (present(viscous_number)) vn = viscous_number
    if (nu0 > 0.0_wp) dt = min(dt, vn * h * h / nu0)
  end function timestep_limit

end module sph_timestep
