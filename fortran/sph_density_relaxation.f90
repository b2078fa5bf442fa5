!> Density relaxation towards the particle spacing, for runs with particle shifting.
!> Shifting moves particles without the continuity equation seeing it, and the shift's first-order
!> density update (rho += dr . grad rho) re-interpolates the field without tying it to the spacing;
!> with the corrected pressure difference, exact for any particle volumes, nothing then pulls a
!> spread-out set of particles together again, and a channel's water column inflates by a third
!> while its density rises (docs/pressure.md). Here every fluid particle with a full kernel support
!> relaxes, at the rate 1/tau, towards the density its neighbours' spacing implies:
!>   d rho_i / dt += w_i (rho_sum,i / S0 - rho_i) / tau,   rho_sum,i = sum_j m_j W_ij (self, walls included),
!> S0 = dx^dim sum W over a simple cubic lattice of spacing dx (the discrete kernel sum, so a
!> particle of the initial lattice is at rest), and w_i = 1 for a full support, 0 near a free
!> surface, judged by the kernel-weighted centroid of the neighbours, |sum_j W_ij r_ji| / sum_j W_ij:
!> unlike sum_j V_j W_ij it does not depend on the particle volumes being right. Measured on the
!> channel: below 0.013 h in the interior (90th percentile, disordered), 0.2 h on the surface row.
!> Gather form (bitwise thread-independent); specialised per dimension and kernel like sph_forces.
module sph_density_relaxation
  use sph_kinds, only: wp
  use sph_particles, only: particles_t, kind_fluid
  use sph_kernels, only: kernel_t, kernel_eval
  use sph_neighbours, only: grid_t, grid_near_seam, grid_seam_pair_kept
  use sph_options, only: kernel_cubic, kernel_wendland
  implicit none
  private
  public :: density_relax, lattice_kernel_sum

  !> centroid offsets (in h) below which the support counts as full, and above which as truncated
  real(wp), parameter :: offset_full = 0.02_wp, offset_cut = 0.05_wp

  interface
    !> The relaxed densities into rwork(1:n), specialised per dimension and kernel (generated from
    !> sph_density_relax_body.inc: sph_density_relaxation_specialised.f90); ierr = 1 where none is.
    module subroutine density_relax_dispatch(p, g, ker, rate, s0, ierr)
      type(particles_t), intent(inout) :: p
      type(grid_t), intent(in) :: g
      type(kernel_t), intent(in) :: ker
      real(wp), intent(in) :: rate, s0
      integer, intent(out) :: ierr
    end subroutine density_relax_dispatch
  end interface

contains

  !> dx^dim sum_k W(|k| dx) over a simple cubic lattice: 1 for an exact quadrature.
  real(wp) function lattice_kernel_sum(ker, dim, dx) result(s0)
    type(kernel_t), intent(in) :: ker
    integer, intent(in) :: dim
    real(wp), intent(in) :: dx
    integer :: a, b, c, nk, c_hi
    real(wp) :: r, w, f
    nk = ceiling(2.0_wp * ker%h / dx) + 1
    c_hi = merge(nk, 0, dim == 3)
    s0 = 0.0_wp
    do c = -c_hi, c_hi
      do b = -nk, nk
        do a = -nk, nk
          r = dx * sqrt(real(a * a + b * b + c * c, wp))
          if (r * r >= ker%support2) cycle
          call kernel_eval(ker, r, w, f)
          s0 = s0 + w
        end do
      end do
    end do
    s0 = s0 * dx**dim
  end function lattice_kernel_sum

  !> One relaxation step of length dt with time scale tau (> 0); s0 from lattice_kernel_sum.
  !> ierr = 1: no routine is specialised for this dimension and kernel.
  subroutine density_relax(p, g, ker, dt, tau, s0, ierr)
    type(particles_t), intent(inout) :: p
    type(grid_t), intent(in) :: g
    type(kernel_t), intent(in) :: ker
    real(wp), intent(in) :: dt, tau, s0
    integer, intent(out) :: ierr
    integer :: i
    ! new densities into rwork first: every particle sees the same configuration
    call density_relax_dispatch(p, g, ker, min(dt / tau, 1.0_wp), s0, ierr)
    if (ierr /= 0) return
    !$omp parallel do default(none) shared(p) private(i)
    do i = 1, p%n
      p%rho(i) = p%rwork(i)
    end do
    !$omp end parallel do
  end subroutine density_relax

end module sph_density_relaxation
