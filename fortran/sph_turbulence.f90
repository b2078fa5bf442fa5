!> Sub-particle-scale (SPS) turbulence closure: a Smagorinsky eddy viscosity from the
!> SPH velocity gradient (Gotoh et al. 2001; Dalrymple & Rogers 2006, as in SPHysics):
!>   S = (G + G^T)/2,  |S| = sqrt(2 S:S),  nu_t = l^2 |S|,
!>   tau/rho = 2 nu_t (S - tr(S) I / dim) - (2/3) C_I dl^2 |S|^2 I.
!> Standard SPS: l = C_s dl. This project's modified SPS (docs/turbulence.md):
!>   l = max(C_s dl, f l_m(z)),  l_m / H = kappa xi sqrt(1 - xi) / (1 + pi Pi xi sin(pi xi)),
!>   xi = (z - z_datum) / H in (0, 1) (Nezu & Rodi 1986), l_m = 0 outside; optionally
!>   l >= l_c in the roughness layer z_c - depth <= z <= z_c (sps_canopy_length),
!> so that near the bed and below the surface the closure carries the Reynolds stress of
!> eddies the particle spacing cannot resolve. The mixing-length part uses the strain rate
!> averaged over the kernel (Shepard): a mixing-length model is a model of the mean shear,
!> and particle-scale noise in |S| would otherwise become eddy viscosity (a disordered
!> particle arrangement then brakes the flow). The stress computed after a force evaluation
!> is used by the next one (one-stage lag, as upstream SPHysics); the modified SPS takes its
!> kernel average in the gather pass of that next evaluation (sph_gather), on its positions.
!> Optionally (physics.sps_nonlinear = c > 0) a quadratic, anisotropic stress joins it:
!>   tau_nl / rho = -c l^2 (a1 (S S - tr(S S) I / dim) + a2 (S W - W S)),  W = (G - G^T) / 2,
!> a1 = 2.54, a2 = -2.94 chosen so that in simple shear (nu_t G = u*^2 (1 - y/h)) the normal
!> stresses differ as Nezu's intensities 2.30 : 1.27 : 1.63 u* exp(-y/h) do at mid-depth
!> (docs/turbulence.md). A linear eddy viscosity has isotropic normal stresses, and so cannot drive
!> the secondary currents of the second kind in a straight channel; this term can.
module sph_turbulence
  use sph_kinds, only: wp, pi
  use sph_manifest, only: kappa   ! von Karman's constant, shared with Python
  use sph_options, only: options_t, visc_sps_modified
  use sph_particles, only: particles_t, kind_fluid
  use sph_resolved_stress, only: unresolved_fraction
  implicit none
  private
  public :: sps_update, sps_strain_magnitude, mixing_length

  !> the quadratic stress's coefficients (see the header; docs/turbulence.md for the calibration)
  real(wp), parameter :: nl_a1 = 2.54_wp, nl_a2 = -2.94_wp

contains

  !> Nezu-Rodi mixing length at height z above the datum z0, depth depth, wake strength wake.
  pure real(wp) function mixing_length(z, z0, depth, wake) result(lm)
    real(wp), intent(in) :: z, z0, depth, wake
    real(wp) :: xi
    lm = 0.0_wp
    if (.not. (depth > 0.0_wp)) return
    xi = (z - z0) / depth
    if (xi <= 0.0_wp .or. xi >= 1.0_wp) return
    lm = depth * kappa * xi * sqrt(1.0_wp - xi) / (1.0_wp + pi * wake * xi * sin(pi * xi))
  end function mixing_length


  !> Eddy viscosity and SPS stress of every fluid particle from the velocity gradient of the
  !> evaluation just made, used by the next evaluation; the modified SPS's mixing-length part takes
  !> the kernel average of |S| that the pair loop left in rwork(n+1:2n) (sph_rates_body.inc).
  subroutine sps_update(p, opt)
    type(particles_t), intent(inout) :: p
    type(options_t), intent(in) :: opt
    integer :: i, a, b, d, trace_dim
    real(wp) :: s(3, 3), s2, smag, trace, l, l_smag, dl, ci_term, lm
    real(wp) :: w(3, 3), nl(3, 3), l2, nu_ml
    logical :: modified, nonlinear, resolved

    d = p%dim
    dl = opt%sps_dl
    if (dl <= 0.0_wp) dl = opt%dx
    l_smag = opt%sps_cs * dl
    modified = opt%viscosity == visc_sps_modified
    nonlinear = opt%sps_nonlinear > 0.0_wp
    ! the mixing length gives way where the particles resolve the stress (sph_resolved_stress)
    resolved = modified .and. opt%sps_resolved_time > 0.0_wp
    ! the deviator's trace divisor: dim, or 3 as upstream SPHysics 2D (a 3D form, quirk 9)
    trace_dim = d
    if (opt%sps_trace_dim > 0) trace_dim = opt%sps_trace_dim
    !$omp parallel do default(none) shared(p, opt, d, dl, l_smag, modified, trace_dim, nonlinear, resolved) &
    !$omp   private(i, a, b, s, s2, smag, trace, l, ci_term, lm, w, nl, l2, nu_ml)
    do i = 1, p%n
      if (p%kind(i) /= kind_fluid) then
        p%sps_tau(:, i) = 0.0_wp
        p%nu_t(i) = 0.0_wp
        if (nonlinear) p%sps_nl(:, i) = 0.0_wp
        cycle
      end if
      s2 = 0.0_wp
      trace = 0.0_wp
      do b = 1, d
        do a = 1, d
          s(a, b) = 0.5_wp * (p%vel_grad(a + d * (b - 1), i) + p%vel_grad(b + d * (a - 1), i))
          s2 = s2 + s(a, b) * s(a, b)
        end do
        trace = trace + s(b, b)
      end do
      smag = sqrt(2.0_wp * s2)
      l = l_smag
      p%nu_t(i) = l * l * smag
      l2 = l * l
      if (modified) then
        lm = opt%sps_blend * mixing_length(p%pos(d, i), opt%sps_datum, opt%sps_depth, opt%sps_wake)
        ! the roughness layer: eddies of the size of the crest's protrusion mix the fluid between
        ! the elements (a constant mixing length, Nikora et al. 2004), so the stress reaches below
        ! the datum instead of ending there
        if (p%pos(d, i) >= opt%sps_canopy_z(1) .and. p%pos(d, i) <= opt%sps_canopy_z(2)) &
          lm = max(lm, opt%sps_canopy_length)
        ! a side wall bounds the eddies as the bed does: l_m <= kappa x the distance to it (3D)
        if (d == 3) lm = min(lm, kappa * max(min(p%pos(2, i) - opt%sps_wall_y_lo, opt%sps_wall_y_hi - p%pos(2, i)), &
                                             0.0_wp))
        if (resolved) p%rwork(2 * p%n + i) = 0.0_wp
        if (lm > l_smag) then
          nu_ml = lm * lm * p%rwork(p%n + i)
          p%nu_t(i) = nu_ml
          l2 = lm * lm
          if (resolved) then
            ! this evaluation's unscaled modelled shear stress nu_t (du/dz + dw/dx) for the bins
            ! (rwork(2n+1:3n) is free after the pair loop), and the eddy viscosity scaled by the
            ! unresolved fraction of the running averages (never below the Smagorinsky part)
            p%rwork(2 * p%n + i) = nu_ml * (p%vel_grad(1 + d * (d - 1), i) + p%vel_grad(d, i))
            p%nu_t(i) = max(unresolved_fraction(p%sps_resolved(1, i), p%sps_resolved(2, i), &
                                                lm * lm * p%sps_resolved(3, i)**2) * nu_ml, &
                            l_smag * l_smag * smag)
          end if
        end if
      end if
      if (nonlinear) then
        ! the quadratic stress (kinematic), from the particle's own gradient and the closure's length
        do b = 1, d
          do a = 1, d
            w(a, b) = 0.5_wp * (p%vel_grad(a + d * (b - 1), i) - p%vel_grad(b + d * (a - 1), i))
          end do
        end do
        nl(1:d, 1:d) = nl_a1 * matmul(s(1:d, 1:d), s(1:d, 1:d)) &
                       + nl_a2 * (matmul(s(1:d, 1:d), w(1:d, 1:d)) - matmul(w(1:d, 1:d), s(1:d, 1:d)))
        do b = 1, d
          nl(b, b) = nl(b, b) - nl_a1 * s2 / real(d, wp)
        end do
        nl(1:d, 1:d) = -opt%sps_nonlinear * l2 * nl(1:d, 1:d)
      end if
      ci_term = (2.0_wp / 3.0_wp) * opt%sps_ci * dl * dl * smag * smag
      if (opt%sps_form == 1) then
        ! eddy-viscosity form: the pair term applies nu_t (sph_rates_body); the stress keeps the
        ! isotropic part only
        p%sps_tau(1:d * d, i) = 0.0_wp
        do b = 1, d
          p%sps_tau(b + d * (b - 1), i) = -ci_term / p%rho(i)
        end do
        ! the anisotropic part in an array of its own: the pair term applies it as a tensor
        if (nonlinear) p%sps_nl(1:d * d, i) = reshape(nl(1:d, 1:d), [d * d]) / p%rho(i)
        cycle
      end if
      do b = 1, d
        do a = 1, d
          p%sps_tau(a + d * (b - 1), i) = 2.0_wp * p%nu_t(i) * s(a, b)
        end do
        p%sps_tau(b + d * (b - 1), i) = p%sps_tau(b + d * (b - 1), i) &
          - 2.0_wp * p%nu_t(i) * trace / real(trace_dim, wp) - ci_term
      end do
      if (nonlinear) p%sps_tau(1:d * d, i) = p%sps_tau(1:d * d, i) + reshape(nl(1:d, 1:d), [d * d])
      ! stored as stress / rho^2 (kinematic stress / rho), the form the pair term uses
      p%sps_tau(1:d * d, i) = p%sps_tau(1:d * d, i) / p%rho(i)
    end do
    !$omp end parallel do
  end subroutine sps_update

  !> rwork(i) = |S| of particle i (the modified SPS averages it in the next pair loop).
  subroutine sps_strain_magnitude(p)
    type(particles_t), intent(inout) :: p
    integer :: i, a, b, d
    real(wp) :: s2, sab
    d = p%dim
    !$omp parallel do default(none) shared(p, d) private(i, a, b, s2, sab)
    do i = 1, p%n
      s2 = 0.0_wp
      do b = 1, d
        do a = 1, d
          sab = 0.5_wp * (p%vel_grad(a + d * (b - 1), i) + p%vel_grad(b + d * (a - 1), i))
          s2 = s2 + sab * sab
        end do
      end do
      p%rwork(i) = sqrt(2.0_wp * s2)
    end do
    !$omp end parallel do
  end subroutine sps_strain_magnitude

end module sph_turbulence
