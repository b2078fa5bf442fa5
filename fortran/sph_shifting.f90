!> Particle shifting (Lind et al. 2012; Skillen et al. 2013): every fluid particle moves by
!> dr = -D grad C, D = A h U dt (U the largest fluid speed), down the gradient of the particle concentration
!>   C_i = sum_j V_j W_ij   (with the anti-clumping factor 1 + 0.2 (W_ij / W(dx))^4),
!> and its velocity and density are corrected to first order, phi += dr . grad phi.
!> Why: once the initial lattice of a sheared flow breaks up, the disordered particles interact
!> through pressure forces that carry a spurious shear stress (a numerical viscosity far above the
!> closure's); keeping the distribution near-uniform removes that. On a free surface (divergence
!> of position below dim - 1/2) only the tangential part of the shift is kept.
!> The sums are taken inside the pair loop (sph_rates_body.inc) of the first force evaluation of a
!> step, on the state the previous step left and with that step's dt, and the shift is applied
!> right after that evaluation, before the step starts from the shifted state: the same sums on
!> the same configuration as a pass of its own after the step, without the extra neighbour
!> sweep. (The rates of that first evaluation see the configuration before the shift, a
!> difference of the order of the shift's own first-order correction.)
module sph_shifting
  use sph_kinds, only: wp
  use sph_particles, only: particles_t, kind_fluid
  use sph_transport, only: transport_t, transport_max
  use sph_kernels, only: kernel_t, kernel_eval
  implicit none
  private
  public :: shift_params_t, shifting_setup, shifting_move

  !> The scalars of one shift (for the pair loop).
  type shift_params_t
    logical :: active = .false.          !< take the shifting sums in this evaluation
    real(wp) :: diffusion = 0.0_wp       !< D = A h U dt
    real(wp) :: inv_w_dx = 1.0_wp        !< 1 / W(dx), the scale of the anti-clumping term
    real(wp) :: max_shift = 0.0_wp       !< safeguard on the shift length
    real(wp) :: surface_div = 0.0_wp     !< divergence of position below which a particle is on a free surface
  end type shift_params_t

contains

  !> The shift's scalars for coefficient A (> 0) after a step of length dt.
  !> t: the ranks of a decomposed run (the largest speed is taken over all of them).
  subroutine shifting_setup(sp, p, ker, coefficient, dt, dx, t)
    type(shift_params_t), intent(out) :: sp
    type(particles_t), intent(in) :: p
    type(kernel_t), intent(in) :: ker
    real(wp), intent(in) :: coefficient, dt, dx
    type(transport_t), intent(in), optional :: t
    integer :: i
    real(wp) :: speed, f, w_dx, speed_all(1)
    ! largest fluid speed (a max reduction is exact, so thread-independent)
    speed = 0.0_wp
    !$omp parallel do default(none) shared(p) private(i) reduction(max: speed)
    do i = 1, p%n
      if (p%kind(i) == kind_fluid .and. p%ghost(i) == 0) speed = max(speed, sqrt(sum(p%vel(:, i)**2)))
    end do
    !$omp end parallel do
    if (present(t)) then
      speed_all(1) = speed
      call transport_max(t, speed_all)
      speed = speed_all(1)
    end if
    sp%active = .true.
    ! D = A h U dt (Skillen et al. 2013), U the largest fluid speed (Xu et al. 2009) rather than
    ! the particle's own: the slow fluid in a drag layer is sheared and disordered by the fast
    ! flow above, and a local |u| would leave it unshifted (measured: the lattice then breaks up
    ! in the drag layer first)
    sp%diffusion = coefficient * ker%h * speed * dt
    ! W at the particle spacing, the scale of the anti-clumping term (Lind et al. 2012)
    call kernel_eval(ker, dx, w_dx, f)
    sp%inv_w_dx = 1.0_wp / w_dx
    ! the divergence of position is dim inside the fluid and about dim/2 on a free surface
    sp%surface_div = real(p%dim, wp) - 0.5_wp
    ! a safeguard well inside the Verlet skin (0.2 h): the shift is a small correction per step
    sp%max_shift = 0.05_wp * ker%h
  end subroutine shifting_setup

  !> Moves the fluid particles by the shifts of the pair loop (p%shift), all at once so that
  !> every particle saw the same configuration. With `history` (a synchronised Verlet step), the
  !> previous velocity and density (vel_start, rho_start) get the same corrections.
  subroutine shifting_move(p, history)
    type(particles_t), intent(inout) :: p
    logical, intent(in) :: history
    integer :: i, d
    d = p%dim
    !$omp parallel do default(none) shared(p, d, history) private(i)
    do i = 1, p%n
      if (p%kind(i) /= kind_fluid) cycle
      p%pos(:, i) = p%pos(:, i) + p%shift(1:d, i)
      p%vel(:, i) = p%vel(:, i) + p%shift(d + 1:2 * d, i)
      p%rho(i) = p%rho(i) + p%shift(2 * d + 1, i)
      if (history) then
        p%vel_start(:, i) = p%vel_start(:, i) + p%shift(d + 1:2 * d, i)
        p%rho_start(i) = p%rho_start(i) + p%shift(2 * d + 1, i)
      end if
    end do
    !$omp end parallel do
  end subroutine shifting_move

end module sph_shifting
