!> The solver: state, one force evaluation ("stage"), one time step, and the health checks.
module sph_solver
  use sph_kinds, only: wp, sp, max_dim, errmsg_len, err_nonfinite, err_density, err_domain, err_dt_collapse
  use sph_options, only: options_t, options_validate, visc_artificial, visc_sps_modified, sps_pair_mean_harmonic, &
                         integrator_symplectic, integrator_verlet, pair_precision_single
  use sph_particles, only: particles_t, particles_alloc, kind_fluid, kind_boundary
  use sph_kernels, only: kernel_t, kernel_init, kernel_eval
  use sph_eos, only: eos_t, eos_init, eos_update
  use sph_neighbours, only: grid_t, grid_init, grid_update
  use sph_forces, only: pair_params_t, forces_compute, pair_kind_of, viscosity_has_sps
  use sph_density_filter, only: shepard_filter
  use sph_boundaries, only: boundary_update_due, domain_wrap, boundary_wall_velocity, boundary_side_wall_slip
  use sph_integrators, only: integrator_save_start, integrator_linear_update, integrator_symplectic_final, &
                             integrator_verlet_update
  use sph_timestep, only: timestep_limit, explicit_viscous_number
  use sph_turbulence, only: sps_update, sps_strain_magnitude
  use sph_resolved_stress, only: resolved_t, resolved_setup, resolved_stress_update
  use sph_roughness, only: roughness_t, roughness_apply
  use sph_shifting, only: shifting_setup, shifting_move
  use sph_density_relaxation, only: density_relax, lattice_kernel_sum
  use sph_mls_filter, only: mls_filter
  use sph_pressure_split, only: pressure_split_pair_pressure, pressure_split_body_force
  use sph_probes, only: probes_t, probes_due, probes_sample
  use sph_parallel, only: parallel_t, parallel_grid_update, parallel_refresh, refresh_vel_visc, refresh_all, &
                          parallel_owner_of
  use sph_transport, only: transport_max, transport_bcast_int, transport_bcast_text
  use sph_timers, only: n_phases, wall_seconds, phase_neighbours, phase_wall_velocity, phase_pair_forces, &
                        phase_sps, phase_body_forces, phase_integrate, phase_shifting, phase_density_relax, &
                        phase_density_filter, phase_checks, phase_probes
  implicit none
  private
  public :: solver_t, solver_resize, solver_setup, solver_step, solver_advance, solver_check
  public :: solver_evaluate_rates, solver_update_grid, solver_assign_probes

  !> steps between two density relaxations (sph_density_relaxation)
  integer, parameter :: relax_interval = 10
  !> the largest nu dt / h^2 of a synchronised Verlet step (docs/performance.md)
  real(wp), parameter :: verlet_viscous_number = 0.02_wp

  !> Everything a run needs; options and particles are filled from Python before solver_setup.
  type solver_t
    type(options_t) :: opt
    type(particles_t) :: particles
    type(kernel_t) :: kernel
    type(grid_t) :: grid
    type(eos_t) :: eos
    type(pair_params_t) :: pair
    type(roughness_t) :: roughness  !< bed frontal-area profile of the drag term
    type(resolved_t) :: resolved    !< bins of the resolved stress (modified SPS, sps_resolved_time > 0)
    real(wp) :: relax_s0 = 1.0_wp  !< lattice kernel sum of the density relaxation (set up once)
    real(wp) :: time = 0.0_wp      !< simulated time [s]
    real(wp) :: dt = 0.0_wp        !< step to be taken next [s]
    real(wp) :: dt_last = 0.0_wp   !< step taken last [s]
    integer :: step = 0            !< steps taken
    integer :: ready = 0           !< 1 after a successful solver_setup
    integer :: error_code = 0      !< ierr of the last advance (sph_kinds err_*; 0: it succeeded)
    !> the original id of the particle that the last failed check names (-1: none; Python's
    !> SimulationError.particle)
    integer :: error_particle = -1
    type(probes_t) :: probes       !< virtual instruments (inactive unless a case defines them)
    type(parallel_t) :: par        !< the decomposition over MPI ranks (inactive in a one-process run)
    real(wp) :: phase_seconds(n_phases) = 0.0_wp  !< wall time per phase (sph_timers), summed over the run
  end type solver_t

contains

  !> Allocates storage for n particles in dim dimensions (invalidates earlier array views).
  subroutine solver_resize(s, dim, n, ierr, errmsg)
    type(solver_t), intent(inout) :: s
    integer, intent(in) :: dim, n
    integer, intent(out) :: ierr
    character(len=errmsg_len), intent(out) :: errmsg
    ierr = 0
    errmsg = ''
    if (dim < 2 .or. dim > 3) then
      ierr = 1; write (errmsg, '(a,i0,a)') 'invalid dim = ', dim, ': must be 2 or 3'; return
    end if
    if (n < 1 .or. n > 200000000) then
      ierr = 1; write (errmsg, '(a,i0,a)') 'invalid particle count n = ', n, ': must lie in [1, 2e8]'; return
    end if
    call particles_alloc(s%particles, dim, n, ierr)
    if (ierr /= 0) then
      ierr = 1
      write (errmsg, '(a,i0,a,i0,a)') 'out of memory: the particle arrays for n = ', n, ' particles in ', dim, &
        'D do not fit (use a larger geometry.dx or a smaller box)'
      return
    end if
    s%opt%dim = dim
    s%ready = 0
  end subroutine solver_resize

  !> Validates options and particles, builds kernel, equation of state and grid.
  subroutine solver_setup(s, ierr, errmsg)
    type(solver_t), intent(inout) :: s
    integer, intent(out) :: ierr
    character(len=errmsg_len), intent(out) :: errmsg
    integer :: i, d, nfluid

    s%ready = 0
    call options_validate(s%opt, ierr, errmsg)
    if (ierr /= 0) return
    associate (p => s%particles, opt => s%opt)
      if (p%n < 1 .or. p%dim /= opt%dim) then
        ierr = 1
        write (errmsg, '(a,i0,a,i0,a)') 'particles have dim = ', p%dim, ' but options dim = ', opt%dim, &
          ': call resize with the options dimension first'
        return
      end if
      nfluid = 0
      do i = 1, p%n
        if (p%kind(i) /= kind_fluid .and. p%kind(i) /= kind_boundary) then
          ierr = 1; write (errmsg, '(a,i0,a,i0,a)') 'particle ', p%id(i), ' has kind = ', p%kind(i), &
            ': must be 0 (fluid) or 1 (boundary)'; return
        end if
        if (p%kind(i) == kind_fluid) nfluid = nfluid + 1
        if (.not. (p%mass(i) > 0.0_wp) .or. .not. (p%rho(i) > 0.0_wp)) then
          ierr = 1; write (errmsg, '(a,i0,a,es12.5,a,es12.5,a)') 'particle ', p%id(i), ' has mass = ', p%mass(i), &
            ' and rho = ', p%rho(i), ': both must be > 0'; return
        end if
        do d = 1, opt%dim
          if (opt%periodic(d) == 1) cycle
          if (.not. (p%pos(d, i) >= opt%domain_min(d) .and. p%pos(d, i) <= opt%domain_max(d))) then
            ierr = 1; write (errmsg, '(a,i0,a,i0,a,es12.5,a,es12.5,a,es12.5,a)') 'particle ', p%id(i), &
              ' lies outside the domain on axis ', d, ': position ', p%pos(d, i), ' not in [', &
              opt%domain_min(d), ', ', opt%domain_max(d), ']'; return
          end if
        end do
      end do
      if (nfluid == 0) then
        ierr = 1; errmsg = 'no fluid particles: at least one particle must have kind 0 (fluid)'; return
      end if
      call kernel_init(s%kernel, opt%kernel, opt%dim, opt%h, ierr, errmsg, &
                       upstream_constants=opt%kernel_upstream_constants == 1)
      if (ierr /= 0) return
      call eos_init(s%eos, opt%rho0, opt%c0)
      call grid_init(s%grid, opt, p%n, ierr, errmsg)
      if (ierr /= 0) return
      call setup_upstream_pair_options(s)   ! after grid_init: the seam rule lives in the grid
      ! fluid neighbours first in the lists: the shifting's velocity gradient is then a partial
      ! sum of the SPS gradient (sph_rates_body.inc)
      s%grid%fluid_first = opt%shifting > 0.0_wp .and. viscosity_has_sps(opt%viscosity)
      s%relax_s0 = lattice_kernel_sum(s%kernel, opt%dim, opt%dx)
      call resolved_setup(s%resolved, opt%dim, opt%dx, opt%domain_min, opt%domain_max, &
                          opt%viscosity == visc_sps_modified .and. opt%sps_resolved_time > 0.0_wp)
      s%pair%eta2 = (0.1_wp * opt%h)**2
      s%pair%alpha = opt%alpha
      s%pair%nu0 = opt%nu0
      s%pair%delta = opt%density_diffusion
      s%pair%pressure_form = opt%pressure_gradient
      s%pair%pair_kind = pair_kind_of(opt%viscosity, opt%sps_form, opt%sps_pair_mean == sps_pair_mean_harmonic)
      s%pair%pair_real = merge(sp, wp, opt%pair_precision == pair_precision_single)
      if (viscosity_has_sps(opt%viscosity) .and. opt%sps_form == 1) s%pair%nu_t_weight = 0.5_wp
      s%pair%sps_tensor = viscosity_has_sps(opt%viscosity) .and. opt%sps_form == 1 .and. opt%sps_nonlinear > 0.0_wp
      s%pair%delta_h_c0 = opt%density_diffusion * opt%h * opt%c0
      s%pair%rho0_g_over_c2 = opt%rho0 * abs(opt%gravity(opt%dim)) / (opt%c0 * opt%c0)
      call wrap_domain(s)
      call eos_update(s%eos, p)
      p%vel(:, 1:p%n) = merge(p%vel(:, 1:p%n), 0.0_wp, spread(p%kind(1:p%n) == kind_fluid, 1, opt%dim))
    end associate
    s%dt = s%opt%dt
    s%ready = 1
  end subroutine solver_setup

  !> Pair-loop switches of the upstream-compatible options: tensile correction, seam sweep.
  subroutine setup_upstream_pair_options(s)
    type(solver_t), intent(inout) :: s
    real(wp) :: w_dp, f_dp
    s%pair%tensile = s%opt%tensile_dp_ratio > 0.0_wp
    if (s%pair%tensile) then
      call kernel_eval(s%kernel, s%opt%tensile_dp_ratio * s%opt%h, w_dp, f_dp)
      s%pair%inv_w_dp = 1.0_wp / w_dp
    end if
    s%grid%seam_upstream = s%opt%seam_upstream == 1
    if (s%grid%seam_upstream) then
      ! upstream's grid: origin 0.1 h left of the leftmost particle, 2h columns up to the
      ! container end, the last column absorbing the remainder (algorithm notes section 15)
      s%grid%seam_x0 = minval(s%particles%pos(1, 1:s%particles%n)) - 0.1_wp * s%opt%h
      s%grid%seam_inv_cell = 1.0_wp / (2.0_wp * s%opt%h)
      s%grid%seam_ncol = max(1, int((s%opt%domain_max(1) - s%grid%seam_x0) * s%grid%seam_inv_cell))
    end if
  end subroutine setup_upstream_pair_options

  !> One force evaluation on the current state (no time step): the rates are left in the
  !> particle arrays (acc with body force, drho, xsph, vel_grad; sps_tau then holds the
  !> stress of this evaluation). For tests against reference rates.
  subroutine solver_evaluate_rates(s, ierr, errmsg)
    type(solver_t), intent(inout) :: s
    integer, intent(out) :: ierr
    character(len=errmsg_len), intent(out) :: errmsg
    ierr = 0
    errmsg = ''
    if (s%ready /= 1) then
      ierr = 1; errmsg = 'the solver is not set up: call setup after setting options and particles'; return
    end if
    call solver_stage(s, .false., ierr, errmsg)
  end subroutine solver_evaluate_rates

  !> One force evaluation: wrap, neighbour list (rebuilt only when stale), the walls' no-slip
  !> velocity, the pair loop, body force and drag, the SPS stress for the next evaluation. On the
  !> first evaluation of a step the pair loop also takes the shifting sums (applied by
  !> solver_step); with the modified SPS it averages the strain rate of the previous evaluation.
  subroutine solver_stage(s, first, ierr, errmsg)
    type(solver_t), intent(inout) :: s
    logical, intent(in) :: first   !< the first evaluation of a time step (shifting happens there)
    integer, intent(out) :: ierr
    character(len=errmsg_len), intent(out) :: errmsg
    integer :: visc
    real(wp) :: t
    ierr = 0
    errmsg = ''
    t = wall_seconds()
    call wrap_domain(s)
    call lap(s, phase_checks, t)
    call solver_update_grid(s)
    call lap(s, phase_neighbours, t)
    call boundary_wall_velocity(s%particles, s%grid, s%kernel, s%opt%wall_no_slip == 1, ierr)
    if (ierr /= 0) then
      call no_specialisation('wall velocity', errmsg); return
    end if
    if (s%opt%side_wall_slip == 1 .and. s%opt%wall_no_slip == 1) &
      call boundary_side_wall_slip(s%particles, s%opt%side_wall_y)
    ! the halo walls' velocities from their owners (a halo copy has no list of its own)
    if (s%par%active) call parallel_refresh(s%par, s%particles, refresh_vel_visc)
    call lap(s, phase_wall_velocity, t)
    visc = s%opt%viscosity
    ! the modified SPS averages the strain rate of the previous evaluation in the pair loop
    s%pair%strain_average = visc == visc_sps_modified
    if (s%pair%strain_average) call sps_strain_magnitude(s%particles)
    ! the shift of the step just taken (none before the first step: dt_last = 0)
    s%pair%shift%active = .false.
    if (first .and. s%opt%shifting > 0.0_wp .and. s%dt_last > 0.0_wp) &
      call shifting_setup(s%pair%shift, s%particles, s%kernel, s%opt%shifting, s%dt_last, s%opt%dx, s%par%t)
    if (s%opt%pressure_split == 1) call pressure_split_pair_pressure(s%particles, s%opt%rho0, &
      s%opt%gravity(s%opt%dim), s%opt%pressure_split_level)
    call lap(s, phase_sps, t)
    call forces_compute(s%particles, s%grid, s%kernel, s%pair, ierr)
    if (ierr /= 0) then
      call no_specialisation('pair loop', errmsg); return
    end if
    call lap(s, phase_pair_forces, t)
    call add_body_force(s%particles, s%opt%gravity)
    if (s%opt%pressure_split == 1) call pressure_split_body_force(s%particles, s%opt%rho0, &
      s%opt%gravity(s%opt%dim), s%opt%pressure_split_level)
    call roughness_apply(s%particles, s%roughness, s%opt)
    call lap(s, phase_body_forces, t)
    ! the SPS stress of this evaluation is used by the next one
    if (viscosity_has_sps(visc)) call sps_update(s%particles, s%opt)
    ! the running averages of the resolved and modelled stress (one or two evaluations a step)
    if (s%resolved%active) call resolved_stress_update(s%resolved, s%particles, &
      min(1.0_wp, s%dt / (merge(1.0_wp, 2.0_wp, s%opt%integrator == integrator_verlet) * s%opt%sps_resolved_time)), &
      s%par%t)
    call lap(s, phase_sps, t)
  end subroutine solver_stage

  !> The neighbour list valid for the current positions: grid_update, or across the ranks of a
  !> decomposed run (sph_parallel: the shared rebuild decision, migration, the halo).
  subroutine solver_update_grid(s)
    type(solver_t), intent(inout) :: s
    if (s%par%active) then
      call parallel_grid_update(s%par, s%grid, s%particles, s%phase_seconds(phase_pair_forces))
      if (s%par%columns_changed) then
        call solver_assign_probes(s)
        s%par%columns_changed = .false.
      end if
    else
      call grid_update(s%grid, s%particles)
    end if
  end subroutine solver_update_grid

  !> Each probe to the rank whose slab holds it (a decomposed run; after a rebalance again).
  subroutine solver_assign_probes(s)
    type(solver_t), intent(inout) :: s
    integer :: k
    if (s%probes%active /= 1 .or. .not. s%par%active) return
    do k = 1, s%probes%n
      s%probes%here(k) = merge(1, 0, parallel_owner_of(s%par, s%grid, s%probes%at(:, k)) == s%par%t%rank)
    end do
  end subroutine solver_assign_probes

  !> The largest eddy viscosity of the particles this process advances, over all ranks.
  real(wp) function largest_eddy_viscosity(s) result(nu_max)
    type(solver_t), intent(in) :: s
    real(wp) :: m(1)
    m(1) = maxval(s%particles%nu_t(1:s%particles%n), mask=s%particles%ghost(1:s%particles%n) == 0)
    call transport_max(s%par%t, m)
    nu_max = m(1)
  end function largest_eddy_viscosity

  !> The message of a dispatcher that found no specialised routine (fortran/specialisations.toml).
  subroutine no_specialisation(what, errmsg)
    character(len=*), intent(in) :: what
    character(len=errmsg_len), intent(out) :: errmsg
    errmsg = 'no ' // what // ' is built for this combination of dim, kernel and viscosity: ' // &
      'add it to fortran/specialisations.toml'
  end subroutine no_specialisation

  !> Moves the particles by the shift that the first evaluation of the step computed (if any):
  !> the step then starts from the shifted state.
  subroutine apply_shift(s)
    type(solver_t), intent(inout) :: s
    real(wp) :: t
    if (.not. s%pair%shift%active) return
    t = wall_seconds()
    call shifting_move(s%particles, verlet_synced(s))
    call eos_update(s%eos, s%particles)
    call wrap_domain(s)
    call lap(s, phase_shifting, t)
  end subroutine apply_shift

  !> A Verlet run whose corrections act on both leap-frog histories (opt%verlet_sync): a change to
  !> rho^n alone would reach only one of the two interleaved chains (rho^n+1 comes from rho^n-1).
  logical function verlet_synced(s)
    type(solver_t), intent(in) :: s
    verlet_synced = s%opt%integrator == integrator_verlet .and. s%opt%verlet_sync == 1
  end function verlet_synced

  !> rwork(3n+1:4n) = rho, before a correction of the density (carry_density_change).
  subroutine save_density(p)
    type(particles_t), intent(inout) :: p
    integer :: i
    !$omp parallel do default(none) shared(p) private(i)
    do i = 1, p%n
      p%rwork(3 * p%n + i) = p%rho(i)
    end do
    !$omp end parallel do
  end subroutine save_density

  !> The change of rho since save_density, added to the previous density of the Verlet history.
  subroutine carry_density_change(p)
    type(particles_t), intent(inout) :: p
    integer :: i
    !$omp parallel do default(none) shared(p) private(i)
    do i = 1, p%n
      p%rho_start(i) = p%rho_start(i) + (p%rho(i) - p%rwork(3 * p%n + i))
    end do
    !$omp end parallel do
  end subroutine carry_density_change

  !> Adds the wall time since t to phase `phase` and restarts t.
  subroutine lap(s, phase, t)
    type(solver_t), intent(inout) :: s
    integer, intent(in) :: phase
    real(wp), intent(inout) :: t
    real(wp) :: now
    now = wall_seconds()
    s%phase_seconds(phase) = s%phase_seconds(phase) + (now - t)
    t = now
  end subroutine lap

  !> Periodic wrap and symmetry-plane reflection of the particles.
  subroutine wrap_domain(s)
    type(solver_t), intent(inout) :: s
    call domain_wrap(s%particles, s%opt%periodic, s%opt%domain_min, s%opt%domain_max, s%opt%symmetry_axis)
  end subroutine wrap_domain

  !> Adds the body force to fluid accelerations; boundary particles do not move.
  subroutine add_body_force(p, gravity)
    type(particles_t), intent(inout) :: p
    real(wp), intent(in) :: gravity(max_dim)
    integer :: i
    !$omp parallel do default(none) shared(p, gravity) private(i)
    do i = 1, p%n
      if (p%kind(i) == kind_fluid) then
        p%acc(:, i) = p%acc(:, i) + gravity(1:p%dim)
      else
        p%acc(:, i) = 0.0_wp
        p%xsph(:, i) = 0.0_wp
      end if
    end do
    !$omp end parallel do
  end subroutine add_body_force

  !> One time step of the selected integrator, then the density filter and the health check.
  subroutine solver_step(s, ierr, errmsg)
    type(solver_t), intent(inout) :: s
    integer, intent(out) :: ierr
    character(len=errmsg_len), intent(out) :: errmsg
    real(wp) :: dt, dt_next, rho_floor, nu_dt, t
    logical :: bnd

    ierr = 0
    errmsg = ''
    if (s%ready /= 1) then
      ierr = 1; errmsg = 'the solver is not set up: call setup after setting options and particles'; return
    end if
    dt = s%dt
    bnd = boundary_update_due(s%step + 1, s%opt%boundary_update_interval)
    rho_floor = -huge(1.0_wp)
    if (s%opt%boundary_density_clip == 1) rho_floor = s%opt%rho0
    nu_dt = 0.0_wp
    if (s%opt%viscosity /= visc_artificial) nu_dt = s%opt%nu0 + largest_eddy_viscosity(s)

    if (s%opt%integrator == integrator_verlet) then
      call verlet_step(s, dt, bnd, rho_floor, nu_dt, dt_next, ierr, errmsg)
      if (ierr /= 0) return
    else
      call solver_stage(s, .true., ierr, errmsg)
      if (ierr /= 0) return
      call apply_shift(s)
      t = wall_seconds()
      dt_next = huge(1.0_wp)
      if (s%opt%variable_dt == 1) dt_next = timestep_limit(s%particles, s%opt%h, s%opt%cfl, nu_dt, t=s%par%t)
      call integrator_save_start(s%particles)
      call integrator_linear_update(s%particles, 0.5_wp * dt, s%opt%xsph_eps, bnd, rho_floor)
      call eos_update(s%eos, s%particles)
      call lap(s, phase_integrate, t)

      call solver_stage(s, .false., ierr, errmsg)
      if (ierr /= 0) return
      t = wall_seconds()
      if (s%opt%integrator == integrator_symplectic) then
        call integrator_symplectic_final(s%particles, dt, bnd, rho_floor)
      else
        call integrator_linear_update(s%particles, dt, s%opt%xsph_eps, bnd, rho_floor)
      end if
      call eos_update(s%eos, s%particles)
      if (s%opt%variable_dt == 1) dt_next = min(dt_next, timestep_limit(s%particles, s%opt%h, s%opt%cfl, nu_dt, t=s%par%t))
      call lap(s, phase_integrate, t)
    end if
    t = wall_seconds()

    s%step = s%step + 1
    s%time = s%time + dt
    s%dt_last = dt
    if (s%opt%variable_dt == 1) s%dt = dt_next

    ! end-of-step state inside the domain (outputs, checks)
    call wrap_domain(s)
    call lap(s, phase_checks, t)
    ! the relaxation is slow (tau of 0.1-1 s against steps of 1e-4 s): every relax_interval steps
    ! with the rate of that many steps costs a tenth and acts the same
    if (s%opt%density_relax_time > 0.0_wp .and. every_nth(s%step, relax_interval)) then
      call solver_update_grid(s)
      call lap(s, phase_neighbours, t)
      if (verlet_synced(s)) call save_density(s%particles)
      call density_relax(s%particles, s%grid, s%kernel, relax_interval * dt, s%opt%density_relax_time, &
                         s%relax_s0, ierr)
      if (ierr /= 0) then
        call no_specialisation('density relaxation', errmsg); return
      end if
      if (verlet_synced(s)) call carry_density_change(s%particles)
      call eos_update(s%eos, s%particles)
      call lap(s, phase_density_relax, t)
    end if
    ! density filters (the case allows one of them)
    if (every_nth(s%step, s%opt%shepard_interval) .or. every_nth(s%step, s%opt%mls_interval)) then
      call solver_update_grid(s)
      call lap(s, phase_neighbours, t)
      if (verlet_synced(s)) call save_density(s%particles)
      if (every_nth(s%step, s%opt%shepard_interval)) then
        call shepard_filter(s%particles, s%grid, s%kernel, ierr)
        if (ierr /= 0) then
          call no_specialisation('kernel average', errmsg); return
        end if
      end if
      if (every_nth(s%step, s%opt%mls_interval)) then
        call mls_filter(s%particles, s%grid, s%kernel, ierr)
        if (ierr /= 0) then
          call no_specialisation('MLS density filter', errmsg); return
        end if
      end if
      if (verlet_synced(s)) call carry_density_change(s%particles)
      call eos_update(s%eos, s%particles)
      call lap(s, phase_density_filter, t)
    end if
    call solver_check(s, ierr, errmsg)
    call lap(s, phase_checks, t)
  end subroutine solver_step

  !> True on every interval-th step; interval <= 0 means never.
  pure logical function every_nth(step, interval)
    integer, intent(in) :: step, interval
    every_nth = .false.
    if (interval > 0) every_nth = mod(step, interval) == 0
  end function every_nth

  !> One Verlet step (one force evaluation): leap-frog from the state one step back, an
  !> Euler step every verlet_euler_every steps (and at the first step unless
  !> verlet_first_euler = 0: upstream starts with v^-1 = v^0, i.e. twice the acceleration).
  !> The previous state lives in vel_start/rho_start (Verlet needs no start-of-step copy).
  !> With variable dt the new step is used at once, as upstream.
  subroutine verlet_step(s, dt, bnd, rho_floor, nu_dt, dt_next, ierr, errmsg)
    type(solver_t), intent(inout) :: s
    real(wp), intent(inout) :: dt
    logical, intent(in) :: bnd
    real(wp), intent(in) :: rho_floor, nu_dt
    real(wp), intent(out) :: dt_next
    integer, intent(out) :: ierr
    character(len=errmsg_len), intent(out) :: errmsg
    logical :: euler
    real(wp) :: t
    if (s%step == 0) call integrator_save_start(s%particles)
    call solver_stage(s, .true., ierr, errmsg)
    if (ierr /= 0) return
    call apply_shift(s)
    t = wall_seconds()
    dt_next = dt
    if (s%opt%variable_dt == 1) then
      ! a leap-frog step amplifies diffusion (measured: blow-up at nu dt / h^2 = 0.125); the
      ! synchronised Verlet keeps nu dt / h^2 below verlet_viscous_number (upstream's keeps 0.125)
      dt = timestep_limit(s%particles, s%opt%h, s%opt%cfl, nu_dt, &
                          merge(verlet_viscous_number, explicit_viscous_number, verlet_synced(s)), s%par%t)
      dt_next = dt
    end if
    euler = mod(s%step + 1, s%opt%verlet_euler_every) == 0 .or. (s%step == 0 .and. s%opt%verlet_first_euler == 1)
    call integrator_verlet_update(s%particles, dt, s%opt%xsph_eps, euler, bnd, rho_floor)
    call eos_update(s%eos, s%particles)
    call lap(s, phase_integrate, t)
  end subroutine verlet_step

  !> Steps until time >= t_end or max_steps steps were taken; stops at the first error.
  subroutine solver_advance(s, t_end, max_steps, ierr, errmsg)
    type(solver_t), intent(inout) :: s
    real(wp), intent(in) :: t_end
    integer, intent(in) :: max_steps
    integer, intent(out) :: ierr
    character(len=errmsg_len), intent(out) :: errmsg
    integer :: k
    real(wp) :: t
    ierr = 0
    errmsg = ''
    do k = 1, max_steps
      ! a relative tolerance keeps fixed-step runs from taking one extra step to round-off
      if (s%time >= t_end - 1.0e-9_wp * s%dt) exit
      call solver_step(s, ierr, errmsg)
      if (ierr /= 0) return
      ! probes only read the state: the run is the same with or without them
      if (probes_due(s%probes, s%time)) then
        t = wall_seconds()
        ! the halo copies as their owners hold them now (the step moved both)
        if (s%par%active) call parallel_refresh(s%par, s%particles, refresh_all)
        call probes_sample(s%probes, s%particles, s%grid, s%kernel, s%time, s%step, s%par%t)
        call lap(s, phase_probes, t)
      end if
    end do
  end subroutine solver_advance

  !> Stops a blown-up run: non-finite values, densities outside the window, particles
  !> outside the domain. Names the step, time, worst particle (0-based id) and quantity.
  subroutine solver_check(s, ierr, errmsg)
    type(solver_t), intent(inout) :: s
    integer, intent(out) :: ierr
    character(len=errmsg_len), intent(out) :: errmsg
    integer :: i, d, worst, worst_axis
    real(wp) :: lo, hi, dev, worst_dev, v2, worst_rho, worst_pos, failed(1)
    integer :: root, code(2)
    logical :: bad_value
    character(len=8) :: kname

    ierr = 0
    errmsg = ''
    s%error_particle = -1
    associate (p => s%particles, opt => s%opt)
      ! the common case, a healthy state, costs one parallel sweep of exact reductions; only a
      ! failed check searches (serially) for the particle to name
      lo = opt%rho_min_ratio * opt%rho0
      hi = opt%rho_max_ratio * opt%rho0
      bad_value = .false.
      worst_rho = 0.0_wp
      worst_pos = 0.0_wp
      !$omp parallel do default(none) shared(s, lo, hi) private(i, d, v2) &
      !$omp   reduction(.or.: bad_value) reduction(max: worst_rho, worst_pos)
      do i = 1, s%particles%n
        if (s%particles%ghost(i) /= 0) cycle
        v2 = sum(s%particles%pos(:, i)**2) + sum(s%particles%vel(:, i)**2) + s%particles%rho(i)
        bad_value = bad_value .or. .not. (abs(v2) <= huge(1.0_wp))
        worst_rho = max(worst_rho, lo - s%particles%rho(i), s%particles%rho(i) - hi)
        do d = 1, s%opt%dim
          if (s%opt%periodic(d) == 1) cycle
          worst_pos = max(worst_pos, s%opt%domain_min(d) - s%particles%pos(d, i), &
                          s%particles%pos(d, i) - s%opt%domain_max(d))
        end do
      end do
      !$omp end parallel do
      if (s%grid%build_failed) then
        ierr = 1
        call no_specialisation('neighbour-list build', errmsg)
        return
      end if
      if (s%par%active) then
        ! a failure on any rank stops every rank: the rank that holds the particle names it
        failed(1) = 0.0_wp
        if (bad_value .or. worst_rho > 0.0_wp .or. worst_pos > 0.0_wp) failed(1) = real(s%par%t%nranks - s%par%t%rank, wp)
        call transport_max(s%par%t, failed)
        if (failed(1) > 0.0_wp) then
          ! the lowest failing rank names its particle; every rank reports that message
          root = s%par%t%nranks - nint(failed(1))
          if (root == s%par%t%rank) call name_the_failure()
          code = [ierr, s%error_particle]
          call transport_bcast_int(s%par%t, code, root)
          ierr = code(1)
          s%error_particle = code(2)
          call transport_bcast_text(s%par%t, errmsg, root)
          return
        end if
      end if
      if (bad_value .or. worst_rho > 0.0_wp .or. worst_pos > 0.0_wp) call name_the_failure()
      if (ierr /= 0) return
      if (opt%variable_dt == 1 .and. s%dt < opt%dt_min) then
        ierr = err_dt_collapse
        write (errmsg, '(a,i0,a,es12.5,a,es12.5,a,es12.5,a)') 'time step collapsed at step ', s%step, ', t = ', &
          s%time, ' s: dt = ', s%dt, ' below dt_min = ', opt%dt_min, ' (the flow is blowing up)'
      end if
    end associate

  contains

    !> The serial search of the failed check: the particle and quantity to name.
    subroutine name_the_failure()
    associate (p => s%particles, opt => s%opt)
      ! non-finite state (the smallest id, for a reproducible message)
      worst = 0
      do i = 1, p%n
        if (p%ghost(i) /= 0) cycle
        v2 = sum(p%pos(:, i)**2) + sum(p%vel(:, i)**2) + p%rho(i)
        if (.not. (abs(v2) <= huge(1.0_wp))) then
          if (worst == 0) then
            worst = i
          else if (p%id(i) < p%id(worst)) then
            worst = i
          end if
        end if
      end do
      if (worst > 0) then
        ierr = err_nonfinite
        s%error_particle = p%id(worst)
        write (errmsg, '(a,i0,a,es12.5,a,i0,a)') 'blow-up at step ', s%step, ', t = ', s%time, &
          ' s: particle ', p%id(worst), ' has a non-finite position, velocity or density (NaN or Inf)'
        return
      end if
      ! density window
      lo = opt%rho_min_ratio * opt%rho0
      hi = opt%rho_max_ratio * opt%rho0
      worst = 0
      worst_dev = 0.0_wp
      do i = 1, p%n
        if (p%ghost(i) /= 0) cycle
        dev = max(lo - p%rho(i), p%rho(i) - hi)
        if (dev > worst_dev) then
          worst_dev = dev
          worst = i
        end if
      end do
      if (worst > 0) then
        ierr = err_density
        s%error_particle = p%id(worst)
        kname = 'fluid'
        if (p%kind(worst) == kind_boundary) kname = 'boundary'
        write (errmsg, '(a,i0,a,es12.5,a,i0,a,a,a,es12.5,a,es12.5,a,es12.5,a)') 'blow-up at step ', s%step, &
          ', t = ', s%time, ' s: density of particle ', p%id(worst), ' (', trim(kname), ') = ', p%rho(worst), &
          ' is outside the window [', lo, ', ', hi, '] set by rho_min_ratio, rho_max_ratio'
        return
      end if
      ! domain limits on non-periodic axes
      worst = 0
      worst_axis = 0
      worst_dev = 0.0_wp
      do i = 1, p%n
        if (p%ghost(i) /= 0) cycle
        do d = 1, opt%dim
          if (opt%periodic(d) == 1) cycle
          dev = max(opt%domain_min(d) - p%pos(d, i), p%pos(d, i) - opt%domain_max(d))
          if (dev > worst_dev) then
            worst_dev = dev
            worst = i
            worst_axis = d
          end if
        end do
      end do
      if (worst > 0) then
        ierr = err_domain
        s%error_particle = p%id(worst)
        write (errmsg, '(a,i0,a,es12.5,a,i0,a,i0,a,es12.5,a,es12.5,a,es12.5,a)') 'particle left the domain at step ', &
          s%step, ', t = ', s%time, ' s: particle ', p%id(worst), ' on axis ', worst_axis, ' at ', &
          p%pos(worst_axis, worst), ' outside [', opt%domain_min(worst_axis), ', ', opt%domain_max(worst_axis), &
          '] (enlarge domain_min/domain_max)'
        return
      end if
    end associate
    end subroutine name_the_failure
  end subroutine solver_check

end module sph_solver
