!> Moving-least-squares (first-order) density filter (Dilts 1999; Colagrossi & Landrini 2003),
!> as upstream SPHysics' MLS option: for every fluid particle a, over its fluid neighbours b
!> (self included, V = m / rho before the filter),
!>   A_a = sum_b V_b W_ab p_ab p_ab^T,  p_ab = (1, r_a - r_b),  beta_a = A_a^-1 e_1,
!>   rho_a <- sum_b m_b (beta_0 + beta_r . (r_a - r_b)) W_ab.
!> The corrected kernel reproduces linear density fields exactly. Where A_a is (nearly)
!> singular (isolated particles) the zeroth-order (Shepard) weight 1 / A_11 is used, as upstream.
!> Runs every N steps, so the kernel is evaluated through kernel_eval rather than inlined; the
!> neighbours come from the pair walk (sph_pair_walk.inc), specialised per dimension and kernel.
module sph_mls_filter
  use sph_kinds, only: wp
  use sph_particles, only: particles_t, kind_fluid
  use sph_kernels, only: kernel_t, kernel_eval
  use sph_neighbours, only: grid_t, grid_near_seam, grid_seam_pair_kept
  use sph_options, only: kernel_cubic, kernel_wendland
  implicit none
  private
  public :: mls_filter, solve_first_column

  interface
    !> The filtered densities into rwork(1:n), specialised per dimension and kernel (generated from
    !> sph_mls_body.inc: sph_mls_filter_specialised.f90); ierr = 1 where none is.
    module subroutine mls_dispatch(p, g, ker, ierr)
      type(particles_t), intent(inout) :: p
      type(grid_t), intent(in) :: g
      type(kernel_t), intent(in) :: ker
      integer, intent(out) :: ierr
    end subroutine mls_dispatch
  end interface

contains

  !> Replaces the density of every fluid particle by its MLS interpolation (neighbours through
  !> the pair walk of sph_neighbours); ierr = 1 when no routine is built for the dimension and kernel.
  subroutine mls_filter(p, g, ker, ierr)
    type(particles_t), intent(inout) :: p
    type(grid_t), intent(in) :: g
    type(kernel_t), intent(in) :: ker
    integer, intent(out) :: ierr
    call mls_dispatch(p, g, ker, ierr)
    if (ierr /= 0) return
    p%rho(1:p%n) = p%rwork(1:p%n)
  end subroutine mls_filter

  !> beta = first column of A^-1 (A symmetric, order m), by Gaussian elimination with
  !> partial pivoting; singular when a pivot falls below 1e-12 of the largest entry.
  pure subroutine solve_first_column(amat, m, beta, singular)
    real(wp), intent(in) :: amat(4, 4)
    integer, intent(in) :: m
    real(wp), intent(out) :: beta(4)
    logical, intent(out) :: singular
    real(wp) :: a(4, 5), scale, fac, row(5)
    integer :: c, r, piv

    beta = 0.0_wp
    a = 0.0_wp
    a(1:m, 1:m) = amat(1:m, 1:m)
    a(1, m + 1) = 1.0_wp
    scale = maxval(abs(amat(1:m, 1:m)))
    singular = .not. (scale > 1.0e-300_wp)
    if (singular) return
    do c = 1, m
      piv = c - 1 + maxloc(abs(a(c:m, c)), 1)
      if (abs(a(piv, c)) < 1.0e-12_wp * scale) then
        singular = .true.
        return
      end if
      if (piv /= c) then
        row(1:m + 1) = a(c, 1:m + 1)
        a(c, 1:m + 1) = a(piv, 1:m + 1)
        a(piv, 1:m + 1) = row(1:m + 1)
      end if
      do r = c + 1, m
        fac = a(r, c) / a(c, c)
        a(r, c:m + 1) = a(r, c:m + 1) - fac * a(c, c:m + 1)
      end do
    end do
    do r = m, 1, -1
      beta(r) = (a(r, m + 1) - sum(a(r, r + 1:m) * beta(r + 1:m))) / a(r, r)
    end do
  end subroutine solve_first_column

end module sph_mls_filter
