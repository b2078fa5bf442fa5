!> Shepard (zeroth-order) density filter, applied every N steps:
!>   rho_i <- sum_j m_j W_ij / sum_j (m_j / rho_j) W_ij  (self term included, fluid only).
!> Specialised per dimension and kernel like sph_forces.
module sph_density_filter
  use sph_kinds, only: wp, max_dim
  use sph_options, only: kernel_cubic, kernel_wendland
  use sph_particles, only: particles_t, kind_fluid
  use sph_kernels, only: kernel_t
  use sph_neighbours, only: grid_t, grid_near_seam
  implicit none
  private
  public :: shepard_filter

contains

  !> Replaces the density of every fluid particle by its Shepard interpolation.
  subroutine shepard_filter(p, g, ker)
    type(particles_t), intent(inout) :: p
    type(grid_t), intent(in) :: g
    type(kernel_t), intent(in) :: ker

    if (p%dim == 2 .and. ker%kind == kernel_cubic) &
      call shepard_2d_cubic(p%n, p%pos, p%rho, p%mass, p%kind, g, ker, p%rwork)
    if (p%dim == 2 .and. ker%kind == kernel_wendland) &
      call shepard_2d_wendland(p%n, p%pos, p%rho, p%mass, p%kind, g, ker, p%rwork)
    if (p%dim == 3 .and. ker%kind == kernel_cubic) &
      call shepard_3d_cubic(p%n, p%pos, p%rho, p%mass, p%kind, g, ker, p%rwork)
    if (p%dim == 3 .and. ker%kind == kernel_wendland) &
      call shepard_3d_wendland(p%n, p%pos, p%rho, p%mass, p%kind, g, ker, p%rwork)
    p%rho(1:p%n) = p%rwork(1:p%n)
  end subroutine shepard_filter

  subroutine shepard_2d_cubic(n, pos, rho, mass, kind, g, ker, rho_new)
    integer, parameter :: ndim = 2, kernel_kind = kernel_cubic
    include 'sph_shepard_body.inc'
  end subroutine shepard_2d_cubic

  subroutine shepard_2d_wendland(n, pos, rho, mass, kind, g, ker, rho_new)
    integer, parameter :: ndim = 2, kernel_kind = kernel_wendland
    include 'sph_shepard_body.inc'
  end subroutine shepard_2d_wendland

  subroutine shepard_3d_cubic(n, pos, rho, mass, kind, g, ker, rho_new)
    integer, parameter :: ndim = 3, kernel_kind = kernel_cubic
    include 'sph_shepard_body.inc'
  end subroutine shepard_3d_cubic

  subroutine shepard_3d_wendland(n, pos, rho, mass, kind, g, ker, rho_new)
    integer, parameter :: ndim = 3, kernel_kind = kernel_wendland
    include 'sph_shepard_body.inc'
  end subroutine shepard_3d_wendland

end module sph_density_filter
