!> Rates of change from particle interactions, one gathered pair loop per option set:
!> continuity, the symmetric pressure term, artificial (Monaghan 1992) or laminar
!> (Lo & Shao 2002) viscosity, optionally with the SPS stress (sph_turbulence) and the
!> velocity gradient it needs, the XSPH correction and the pair term of the time-step limit.
!>
!> The option choice (dimension, kernel, viscosity) is made once in forces_compute, which
!> calls a routine specialised at build time (tools/gen_specialisations.py writes them from the
!> body sph_rates_body.inc and the axes in fortran/specialisations.toml): the body sees ndim,
!> kernel_kind and visc_kind as constants, so no option is tested inside the pair loop.
module sph_forces
  use sph_kinds, only: wp, sp, max_dim
  use sph_options, only: kernel_cubic, kernel_wendland, visc_artificial, visc_laminar, visc_sps, visc_sps_modified, &
                         visc_laminar_morris
  use sph_particles, only: particles_t, kind_fluid, pf_mass, pf_rho, pf_pr, pf_vol, pf_fluid, pf_sound, pf_nu_t, pf_tau, &
                           pf_strain
  use sph_kernels, only: kernel_t
  use sph_neighbours, only: grid_t, grid_near_seam, grid_seam_pair_kept
  use sph_shifting, only: shift_params_t
  implicit none
  private
  ! kgc_det and kgc_solve are public because the generated pair loops (a submodule) call them:
  ! gfortran drops private procedures that the module itself does not call
  public :: pair_params_t, forces_compute, tensile_r, kgc_det, kgc_solve, pair_kind_of, pair_lanes, viscosity_has_sps
  public :: pair_artificial, pair_laminar, pair_sps_stress, pair_sps_eddy, pair_sps_eddy_harmonic, pair_laminar_morris

  !> The pair terms of the momentum equation, an axis of the specialisations
  !> (fortran/specialisations.toml): artificial viscosity, laminar viscosity, laminar + SPS stress,
  !> laminar + SPS in eddy-viscosity form (eddy viscosity in the pair term, isotropic stress).
  ! pair_sps_eddy_harmonic: the eddy-viscosity form with the harmonic pair mean of nu_t (sps_pair_mean);
  ! pair_laminar_morris: laminar viscosity in Morris et al.'s (1997) form. The codes are names, not
  ! an order: test them by name (viscosity_has_sps), never with >=.
  integer, parameter :: pair_artificial = 1, pair_laminar = 2, pair_sps_stress = 3, pair_sps_eddy = 4, &
                        pair_sps_eddy_harmonic = 5, pair_laminar_morris = 6
  !> partial sums per quantity in the pair loops (sph_rates_body.inc: the lanes are independent, so
  !> they vectorise, and the order is fixed in the source, whatever the vector width)
  integer, parameter :: pair_lanes = 4

  !> Scalars of the pair terms.
  type pair_params_t
    integer :: pair_kind = pair_artificial  !< which pair terms (pair_kind_of)
    integer :: pair_real = wp    !< the real kind of the pair arithmetic (wp or sp: physics.pair_precision)
    real(wp) :: eta2 = 0.0_wp    !< (0.1 h)^2, keeps 1/(r^2 + eta^2) finite
    real(wp) :: alpha = 0.0_wp   !< artificial viscosity coefficient
    real(wp) :: nu0 = 0.0_wp     !< laminar kinematic viscosity
    real(wp) :: delta = 0.0_wp   !< density diffusion coefficient (0: off)
    real(wp) :: delta_h_c0 = 0.0_wp       !< delta h c0
    real(wp) :: rho0_g_over_c2 = 0.0_wp   !< rho0 |g_vertical| / c0^2, the hydrostatic density gradient
    !> tensile correction (Monaghan 2000): + (R_i + R_j) (W / W(dp))^4 in the pressure term
    logical :: tensile = .false.
    real(wp) :: inv_w_dp = 0.0_wp         !< 1 / W(dp)
    integer :: pressure_form = 0 !< 0: symmetric (conservative); 1: pair difference with gradient correction
    !> SPS in eddy-viscosity form: the pair viscosity is nu0 + nu_t_weight (nu_t,i + nu_t,j);
    !> 0 (stress form: the eddy viscosity acts through the SPS stress) or 1/2 (arithmetic mean)
    real(wp) :: nu_t_weight = 0.0_wp
    !> the eddy-viscosity form with the quadratic SPS stress (physics.sps_nonlinear > 0): the pair
    !> loop applies particles_t%sps_nl as a tensor (the stress form has it in sps_tau)
    logical :: sps_tensor = .false.
    !> the modified SPS: kernel average of the strain rate of the previous evaluation (sph_turbulence)
    logical :: strain_average = .false.
    !> particle shifting sums (sph_shifting), on the first evaluation of a step
    type(shift_params_t) :: shift
  end type pair_params_t

  interface
    !> The pair loop specialised for p%dim, ker%kind and prm%pair_kind (generated from sph_rates_body.inc:
    !> sph_forces_specialised.f90, fortran/specialisations.toml); ierr = 1 where none is.
    module subroutine rates_dispatch(p, g, ker, prm, ierr)
      type(particles_t), intent(inout) :: p
      type(grid_t), intent(in) :: g
      type(kernel_t), intent(in) :: ker
      type(pair_params_t), intent(in) :: prm
      integer, intent(out) :: ierr
    end subroutine rates_dispatch
  end interface

contains

  !> Whether viscosity option `visc` (sph_options) is an SPS closure (standard or modified).
  pure logical function viscosity_has_sps(visc)
    integer, intent(in) :: visc
    viscosity_has_sps = visc == visc_sps .or. visc == visc_sps_modified
  end function viscosity_has_sps

  !> The pair terms of viscosity option `visc` (sph_options) with SPS form `sps_form`
  !> (0: stress, 1: eddy viscosity) and, in the eddy-viscosity form, the pair mean of nu_t
  !> (`harmonic`: the harmonic instead of the arithmetic one). 0 for a code it does not know
  !> (options_validate refuses those first): the dispatcher then finds no specialisation.
  pure integer function pair_kind_of(visc, sps_form, harmonic) result(kind)
    integer, intent(in) :: visc, sps_form
    logical, intent(in) :: harmonic
    select case (visc)
    case (visc_artificial)
      kind = pair_artificial
    case (visc_laminar)
      kind = pair_laminar
    case (visc_laminar_morris)
      kind = pair_laminar_morris
    case (visc_sps, visc_sps_modified)
      kind = merge(pair_sps_eddy, pair_sps_stress, sps_form == 1)
      if (kind == pair_sps_eddy .and. harmonic) kind = pair_sps_eddy_harmonic
    case default
      kind = 0
    end select
  end function pair_kind_of

  !> Monaghan (2000) tensile coefficient from P/rho^2 as upstream: 0.01 P/rho^2 for P > 0,
  !> 0.2 |P|/rho^2 otherwise.
  pure elemental real(wp) function tensile_r(p_over_rho2)
    real(wp), intent(in) :: p_over_rho2
    tensile_r = merge(0.01_wp * p_over_rho2, -0.2_wp * p_over_rho2, p_over_rho2 > 0.0_wp)
  end function tensile_r

  !> x = M^-1 s for the gradient-correction matrix M of one particle (ndim x ndim, column
  !> major). Where M is near singular (a particle with few neighbours) s is returned as it is.
  pure function kgc_det(ndim, m) result(det)
    integer, intent(in) :: ndim
    real(wp), intent(in) :: m(ndim * ndim)
    real(wp) :: det
    if (ndim == 2) then
      det = m(1) * m(4) - m(2) * m(3)
    else
      det = m(1) * (m(5) * m(9) - m(8) * m(6)) - m(4) * (m(2) * m(9) - m(8) * m(3)) + m(7) * (m(2) * m(6) - m(5) * m(3))
    end if
  end function kgc_det

  pure function kgc_solve(ndim, m, s) result(x)
    integer, intent(in) :: ndim
    real(wp), intent(in) :: m(ndim * ndim), s(ndim)
    real(wp) :: x(ndim), det, c(3, 3)
    real(wp), parameter :: det_min = 0.05_wp
    x = s
    if (ndim == 2) then
      det = m(1) * m(4) - m(2) * m(3)
      if (det < det_min) return
      x(1) = (m(4) * s(1) - m(3) * s(2)) / det
      x(2) = (m(1) * s(2) - m(2) * s(1)) / det
    else
      ! cofactors of the (symmetric) matrix
      c(1, 1) = m(5) * m(9) - m(8) * m(6)
      c(1, 2) = m(7) * m(6) - m(4) * m(9)
      c(1, 3) = m(4) * m(8) - m(7) * m(5)
      c(2, 1) = m(8) * m(3) - m(2) * m(9)
      c(2, 2) = m(1) * m(9) - m(7) * m(3)
      c(2, 3) = m(7) * m(2) - m(1) * m(8)
      c(3, 1) = m(2) * m(6) - m(5) * m(3)
      c(3, 2) = m(4) * m(3) - m(1) * m(6)
      c(3, 3) = m(1) * m(5) - m(4) * m(2)
      det = m(1) * c(1, 1) + m(4) * c(1, 2) + m(7) * c(1, 3)
      if (det < det_min) return
      x = matmul(transpose(c(1:ndim, 1:ndim)), s) / det
    end if
  end function kgc_solve

  !> acc (without body force), drho, xsph and visc_rate of every particle; with the options that
  !> ask for them, the velocity gradient (SPS), the kernel average of rwork(1:n) (the strain rate
  !> of the previous evaluation) into rwork(n+1:2n), and the shifting sums into p%shift.
  !> ierr = 1: no pair loop is specialised for this dimension, kernel and viscosity.
  subroutine forces_compute(p, g, ker, prm, ierr)
    type(particles_t), intent(inout) :: p
    type(grid_t), intent(in) :: g
    type(kernel_t), intent(in) :: ker
    type(pair_params_t), intent(in) :: prm
    integer, intent(out) :: ierr
    integer :: i, d2
    d2 = 2 * p%dim
    ! the particle volumes m/rho once per evaluation (rwork(2n+1:3n)), not once per pair, and in 3D
    ! the record of what a neighbour's pair terms read (sph_particles: pair_fields; the 2D routines
    ! read the arrays themselves: direct_reads in specialisations.toml)
    !$omp parallel do default(none) shared(p) private(i)
    do i = 1, p%n
      p%rwork(2 * p%n + i) = p%mass(i) / p%rho(i)
    end do
    !$omp end parallel do
    if (p%dim /= 3) then
      call rates_dispatch(p, g, ker, prm, ierr)
      return
    end if
    !$omp parallel do default(none) shared(p, d2) private(i)
    do i = 1, p%n
      p%pair_fields(1:p%dim, i) = p%vel(:, i)
      p%pair_fields(p%dim + 1:d2, i) = p%vel_visc(:, i)
      p%pair_fields(d2 + pf_mass, i) = p%mass(i)
      p%pair_fields(d2 + pf_rho, i) = p%rho(i)
      p%pair_fields(d2 + pf_pr, i) = p%p_over_rho2(i)
      p%pair_fields(d2 + pf_vol, i) = p%rwork(2 * p%n + i)
      p%pair_fields(d2 + pf_fluid, i) = merge(1.0_wp, 0.0_wp, p%kind(i) == kind_fluid)
      p%pair_fields(d2 + pf_sound, i) = p%sound(i)
      p%pair_fields(d2 + pf_nu_t, i) = p%nu_t(i)
      p%pair_fields(d2 + pf_tau, i) = p%sps_tau(1, i)
      ! (set only with the modified SPS; elsewhere a stale value nobody reads)
      p%pair_fields(d2 + pf_strain, i) = p%rwork(i)
    end do
    !$omp end parallel do
    call rates_dispatch(p, g, ker, prm, ierr)
  end subroutine forces_compute

end module sph_forces
