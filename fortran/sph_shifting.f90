!> Particle shifting (Lind et al. 2012; Skillen et al. 2013): after each step every fluid particle
!> moves by dr = -D grad C, D = A h U dt (U the largest fluid speed), down the gradient of the particle concentration
!>   C_i = sum_j V_j W_ij   (with the anti-clumping factor 1 + 0.2 (W_ij / W(dx))^4),
!> and its velocity and density are corrected to first order, phi += dr . grad phi.
!> Why: once the initial lattice of a sheared flow breaks up, the disordered particles interact
!> through pressure forces that carry a spurious shear stress (a numerical viscosity far above the
!> closure's); keeping the distribution near-uniform removes that. On a free surface (divergence
!> of position below dim - 1/2) only the tangential part of the shift is kept. Specialised per
!> dimension and kernel like sph_density_filter; gather form (bitwise thread-independent).
module sph_shifting
  use sph_kinds, only: wp
  use sph_options, only: kernel_cubic, kernel_wendland
  use sph_particles, only: particles_t, kind_fluid
  use sph_kernels, only: kernel_t
  use sph_neighbours, only: grid_t, grid_near_seam
  implicit none
  private
  public :: shifting_apply

contains

  !> Shifts the fluid particles with coefficient A (> 0) for a step of length dt.
  subroutine shifting_apply(p, g, ker, coefficient, dt, dx)
    type(particles_t), intent(inout) :: p
    type(grid_t), intent(in) :: g
    type(kernel_t), intent(in) :: ker
    real(wp), intent(in) :: coefficient, dt, dx
    integer :: i, d
    real(wp) :: speed
    d = p%dim
    ! largest fluid speed (a max reduction is exact, so thread-independent)
    speed = 0.0_wp
    !$omp parallel do default(none) shared(p) private(i) reduction(max: speed)
    do i = 1, p%n
      if (p%kind(i) == kind_fluid) speed = max(speed, sqrt(sum(p%vel(:, i)**2)))
    end do
    !$omp end parallel do
    if (d == 2 .and. ker%kind == kernel_cubic) &
      call shift_2d_cubic(p%n, p%pos, p%vel, p%rho, p%mass, p%kind, g, ker, dt, coefficient, dx, speed, p%shift)
    if (d == 2 .and. ker%kind == kernel_wendland) &
      call shift_2d_wendland(p%n, p%pos, p%vel, p%rho, p%mass, p%kind, g, ker, dt, coefficient, dx, speed, p%shift)
    if (d == 3 .and. ker%kind == kernel_cubic) &
      call shift_3d_cubic(p%n, p%pos, p%vel, p%rho, p%mass, p%kind, g, ker, dt, coefficient, dx, speed, p%shift)
    if (d == 3 .and. ker%kind == kernel_wendland) &
      call shift_3d_wendland(p%n, p%pos, p%vel, p%rho, p%mass, p%kind, g, ker, dt, coefficient, dx, speed, p%shift)
    ! applied after all shifts are known, so every particle saw the same configuration
    !$omp parallel do default(none) shared(p, d) private(i)
    do i = 1, p%n
      if (p%kind(i) /= kind_fluid) cycle
      p%pos(:, i) = p%pos(:, i) + p%shift(1:d, i)
      p%vel(:, i) = p%vel(:, i) + p%shift(d + 1:2 * d, i)
      p%rho(i) = p%rho(i) + p%shift(2 * d + 1, i)
    end do
    !$omp end parallel do
  end subroutine shifting_apply

  subroutine shift_2d_cubic(n, pos, vel, rho, mass, kind, g, ker, dt, coefficient, dx, speed, out)
    integer, parameter :: ndim = 2, kernel_kind = kernel_cubic
    include 'sph_shifting_body.inc'
  end subroutine shift_2d_cubic

  subroutine shift_2d_wendland(n, pos, vel, rho, mass, kind, g, ker, dt, coefficient, dx, speed, out)
    integer, parameter :: ndim = 2, kernel_kind = kernel_wendland
    include 'sph_shifting_body.inc'
  end subroutine shift_2d_wendland

  subroutine shift_3d_cubic(n, pos, vel, rho, mass, kind, g, ker, dt, coefficient, dx, speed, out)
    integer, parameter :: ndim = 3, kernel_kind = kernel_cubic
    include 'sph_shifting_body.inc'
  end subroutine shift_3d_cubic

  subroutine shift_3d_wendland(n, pos, vel, rho, mass, kind, g, ker, dt, coefficient, dx, speed, out)
    integer, parameter :: ndim = 3, kernel_kind = kernel_wendland
    include 'sph_shifting_body.inc'
  end subroutine shift_3d_wendland

end module sph_shifting
