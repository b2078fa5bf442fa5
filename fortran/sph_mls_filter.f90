!> Moving-least-squares (first-order) density filter (Dilts 1999; Colagrossi & Landrini 2003),
!> as upstream SPHysics' MLS option: for every fluid particle a, over its fluid neighbours b
!> (self included, V = m / rho before the filter),
!>   A_a = sum_b V_b W_ab p_ab p_ab^T,  p_ab = (1, r_a - r_b),  beta_a = A_a^-1 e_1,
!>   rho_a <- sum_b m_b (beta_0 + beta_r . (r_a - r_b)) W_ab.
!> The corrected kernel reproduces linear density fields exactly. Where A_a is (nearly)
!> singular (isolated particles) the zeroth-order (Shepard) weight 1 / A_11 is used, as upstream.
!> Runs every N steps, so the kernel is evaluated through kernel_eval rather than inlined.
module sph_mls_filter
  use sph_kinds, only: wp
  use sph_particles, only: particles_t, kind_fluid
  use sph_kernels, only: kernel_t, kernel_eval
  use sph_neighbours, only: grid_t, grid_near_seam, grid_image
  implicit none
  private
  public :: mls_filter

contains

  !> Replaces the density of every fluid particle by its MLS interpolation.
  subroutine mls_filter(p, g, ker)
    type(particles_t), intent(inout) :: p
    type(grid_t), intent(in) :: g
    type(kernel_t), intent(in) :: ker
    integer :: i, j, k, image, k_lo, k_hi, nd, a, b, pass
    real(wp) :: xi(3), dr(3), sgn(3), r2, w, f, vw, beta(4), amat(4, 4), pv(4), num
    logical :: seam_i, singular

    nd = p%dim
    ! no internal procedures here: inside a parallel region they would see the shared copies
    !$omp parallel do default(none) schedule(static, 32) shared(p, g, ker, nd) &
    !$omp   private(i, j, k, image, k_lo, k_hi, a, b, pass, xi, dr, sgn, r2, w, f, vw, beta, amat, pv, num, &
    !$omp           seam_i, singular)
    do i = 1, p%n
      if (p%kind(i) /= kind_fluid) then
        p%rwork(i) = p%rho(i)
        cycle
      end if
      seam_i = grid_near_seam(g, p%pos(:, i))
      amat = 0.0_wp
      amat(1, 1) = p%mass(i) / p%rho(i) * ker%w0
      beta = 0.0_wp
      num = 0.0_wp
      ! pass 1: the moment matrix (self term above); pass 2: the corrected interpolation
      do pass = 1, 2
        if (pass == 2) then
          call solve_first_column(amat, nd + 1, beta, singular)
          if (singular) then
            beta = 0.0_wp
            beta(1) = 1.0_wp / amat(1, 1)
          end if
          num = beta(1) * ker%w0 * p%mass(i)
        end if
        ! image 2: i reflected at the symmetry plane over its mirror entries
        do image = 1, merge(2, 1, g%nnb_m(i) > 0)
          call grid_image(g, i, p%pos(:, i), image, xi, sgn, k_lo, k_hi)
          do k = k_lo, k_hi
            j = g%nbr(k, i)
            if (p%kind(j) /= kind_fluid) cycle
            dr(1:nd) = xi(1:nd) - p%pos(:, j)
            if (seam_i) dr(1:nd) = dr(1:nd) - g%period(1:nd) * anint(dr(1:nd) * g%inv_period(1:nd))
            r2 = sum(dr(1:nd)**2)
            if (r2 >= ker%support2) cycle
            call kernel_eval(ker, sqrt(r2), w, f)
            dr(1:nd) = sgn(1:nd) * dr(1:nd)     ! back in i's true frame
            if (pass == 1) then
              vw = p%mass(j) / p%rho(j) * w
              pv(1) = 1.0_wp
              pv(2:nd + 1) = dr(1:nd)
              do b = 1, nd + 1
                do a = 1, nd + 1
                  amat(a, b) = amat(a, b) + vw * pv(a) * pv(b)
                end do
              end do
            else
              num = num + p%mass(j) * (beta(1) + sum(beta(2:nd + 1) * dr(1:nd))) * w
            end if
          end do
        end do
      end do
      p%rwork(i) = num
    end do
    !$omp end parallel do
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
