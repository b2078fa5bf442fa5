!> Kernel (Shepard) averages over the fluid neighbours, and the Shepard density filter:
!>   <f>_i = sum_j V_j W_ij f_j / sum_j V_j W_ij  (self included, fluid only, V = m / rho).
!> The Shepard filter (zeroth order), applied every N steps, is the average of the density:
!>   rho_i <- sum_j m_j W_ij / sum_j (m_j / rho_j) W_ij.
!> Specialised per dimension and kernel like sph_forces.
module sph_density_filter
  use sph_kinds, only: wp, max_dim
  use sph_options, only: kernel_cubic, kernel_wendland
  use sph_particles, only: particles_t, kind_fluid
  use sph_kernels, only: kernel_t
  use sph_neighbours, only: grid_t, grid_near_seam
  implicit none
  private
  public :: shepard_filter, kernel_average

contains

  !> Replaces the density of every fluid particle by its Shepard interpolation.
  subroutine shepard_filter(p, g, ker)
    type(particles_t), intent(inout) :: p
    type(grid_t), intent(in) :: g
    type(kernel_t), intent(in) :: ker
    call kernel_average(p, g, ker, p%rho(1:p%n), p%rwork(1:p%n))
    p%rho(1:p%n) = p%rwork(1:p%n)
  end subroutine shepard_filter

  !> Kernel (Shepard) average of a fluid field over the neighbour list.
  subroutine kernel_average(p, g, ker, field, out)
    type(particles_t), intent(in) :: p
    type(grid_t), intent(in) :: g
    type(kernel_t), intent(in) :: ker
    real(wp), intent(in) :: field(:)
    real(wp), intent(out) :: out(:)
    if (p%dim == 2 .and. ker%kind == kernel_cubic) call average_2d_cubic(p%n, p%pos, p%rho, p%mass, field, p%kind, g, ker, out)
    if (p%dim == 2 .and. ker%kind == kernel_wendland) &
      call average_2d_wendland(p%n, p%pos, p%rho, p%mass, field, p%kind, g, ker, out)
    if (p%dim == 3 .and. ker%kind == kernel_cubic) call average_3d_cubic(p%n, p%pos, p%rho, p%mass, field, p%kind, g, ker, out)
    if (p%dim == 3 .and. ker%kind == kernel_wendland) &
      call average_3d_wendland(p%n, p%pos, p%rho, p%mass, field, p%kind, g, ker, out)
  end subroutine kernel_average

  subroutine average_2d_cubic(n, pos, rho, mass, field, kind, g, ker, out)
    integer, parameter :: ndim = 2, kernel_kind = kernel_cubic
    include 'sph_kernel_average_body.inc'
  end subroutine average_2d_cubic

  subroutine average_2d_wendland(n, pos, rho, mass, field, kind, g, ker, out)
    integer, parameter :: ndim = 2, kernel_kind = kernel_wendland
    include 'sph_kernel_average_body.inc'
  end subroutine average_2d_wendland

  subroutine average_3d_cubic(n, pos, rho, mass, field, kind, g, ker, out)
    integer, parameter :: ndim = 3, kernel_kind = kernel_cubic
    include 'sph_kernel_average_body.inc'
  end subroutine average_3d_cubic

  subroutine average_3d_wendland(n, pos, rho, mass, field, kind, g, ker, out)
    integer, parameter :: ndim = 3, kernel_kind = kernel_wendland
    include 'sph_kernel_average_body.inc'
  end subroutine average_3d_wendland

end module sph_density_filter
