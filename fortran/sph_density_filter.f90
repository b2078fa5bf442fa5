!> Kernel (Shepard) averages over the fluid neighbours, and the Shepard density filter:
!>   <f>_i = sum_j V_j W_ij f_j / sum_j V_j W_ij  (self included, fluid only, V = m / rho).
!> The Shepard filter (zeroth order), applied every N steps, is the average of the density:
!>   rho_i <- sum_j m_j W_ij / sum_j (m_j / rho_j) W_ij.
!> Specialised per dimension and kernel like sph_forces (fortran/specialisations.toml).
module sph_density_filter
  use sph_kinds, only: wp, max_dim
  use sph_options, only: kernel_cubic, kernel_wendland
  use sph_particles, only: particles_t, kind_fluid
  use sph_kernels, only: kernel_t
  use sph_neighbours, only: grid_t, grid_near_seam, grid_seam_pair_kept
  implicit none
  private
  public :: shepard_filter, kernel_average

  interface
    !> Kernel (Shepard) average of a fluid field over the neighbour list, specialised per
    !> dimension and kernel (generated from sph_kernel_average_body.inc:
    !> sph_density_filter_specialised.f90); ierr = 1 where no routine is specialised.
    module subroutine kernel_average(p, g, ker, field, out, ierr)
      type(particles_t), intent(in) :: p
      type(grid_t), intent(in) :: g
      type(kernel_t), intent(in) :: ker
      real(wp), intent(in) :: field(:)
      real(wp), intent(out) :: out(:)
      integer, intent(out) :: ierr
    end subroutine kernel_average
  end interface

contains

  !> Replaces the density of every fluid particle by its Shepard interpolation.
  subroutine shepard_filter(p, g, ker, ierr)
    type(particles_t), intent(inout) :: p
    type(grid_t), intent(in) :: g
    type(kernel_t), intent(in) :: ker
    integer, intent(out) :: ierr
    call kernel_average(p, g, ker, p%rho(1:p%n), p%rwork(1:p%n), ierr)
    if (ierr == 0) p%rho(1:p%n) = p%rwork(1:p%n)
  end subroutine shepard_filter

end module sph_density_filter
