!> The thin facade wrapped for Python by f90wrap. Every routine that can fail returns
!> ierr/errmsg (turned into a Python exception by the wrapper); nothing here stops the process.
module sph_api
  use sph_kinds, only: wp, errmsg_len, err_input
  use sph_particles, only: kind_fluid
  use sph_kernels, only: kernel_t, kernel_init, kernel_eval
  use sph_solver, only: solver_t, solver_resize, solver_setup, solver_advance, solver_evaluate_rates, solver_update_grid, &
                        solver_assign_probes
  use sph_roughness, only: roughness_set_profile
  use sph_neighbours, only: grid_restore_list, grid_cell_coords
  use sph_probes, only: probes_setup, probes_sample, probes_take, free_surface_divergence, probe_wave
  use sph_timers, only: phase_names_csv
  use sph_parallel, only: parallel_start, parallel_owned_count
  use sph_transport, only: transport_max, transport_built_with_mpi, transport_seconds
  use sph_exact_sum, only: fixed_kind, to_fixed, from_fixed, exact_sum_reduce
  use sph_manifest, only: n_diagnostics, diag_mass, diag_kinetic_energy, diag_potential_energy, diag_momentum_x, &
                          diag_momentum_y, diag_momentum_z, diag_max_speed, diag_rho_min, diag_rho_max, diag_n_fluid, &
                          diag_boundary_mass, diag_max_acceleration
  !$ use omp_lib, only: omp_set_num_threads, omp_get_max_threads
  implicit none
  private
  public :: solver_t
  public :: api_resize, api_setup, api_advance, api_diagnostics, api_kernel_eval
  public :: api_set_num_threads, api_max_threads, api_set_drag_profile
  public :: api_evaluate_rates
  public :: api_get_neighbour_reference, api_restore_neighbour_list, api_set_clock
  public :: api_probes_setup, api_probes_pending, api_probes_take, api_probes_sample_now
  public :: api_probes_get_state, api_probes_set_state
  public :: api_free_surface_divergence, api_phase_names
  public :: api_parallel_start, api_parallel_info, api_parallel_cells, api_update_grid, api_parallel_seconds


contains

  !> The names of the entries of solver_t%phase_seconds, comma-separated (sph_timers).
  subroutine api_phase_names(names)
    character(len=256), intent(out) :: names
    names = phase_names_csv
  end subroutine api_phase_names

  !> Allocates the particle arrays for n particles in dim dimensions.
  subroutine api_resize(s, dim, n, ierr, errmsg)
    type(solver_t), intent(inout) :: s
    integer, intent(in) :: dim, n
    integer, intent(out) :: ierr
    character(len=512), intent(out) :: errmsg
    call solver_resize(s, dim, n, ierr, errmsg)
  end subroutine api_resize

  !> Validates options and particles and prepares the run.
  subroutine api_setup(s, ierr, errmsg)
    type(solver_t), intent(inout) :: s
    integer, intent(out) :: ierr
    character(len=512), intent(out) :: errmsg
    call solver_setup(s, ierr, errmsg)
  end subroutine api_setup

  !> One force evaluation on the current state, no step (rates left in the particle arrays).
  subroutine api_evaluate_rates(s, ierr, errmsg)
    type(solver_t), intent(inout) :: s
    integer, intent(out) :: ierr
    character(len=512), intent(out) :: errmsg
    call solver_evaluate_rates(s, ierr, errmsg)
  end subroutine api_evaluate_rates

  !> Advances until time >= t_end or max_steps steps; raises on blow-up.
  subroutine api_advance(s, t_end, max_steps, ierr, errmsg)
    type(solver_t), intent(inout) :: s
    real(wp), intent(in) :: t_end
    integer, intent(in) :: max_steps
    integer, intent(out) :: ierr
    character(len=512), intent(out) :: errmsg
    if (max_steps < 0) then
      ierr = err_input; s%error_code = ierr
      write (errmsg, '(a,i0,a)') 'invalid max_steps = ', max_steps, ': must be >= 0'; return
    end if
    call solver_advance(s, t_end, max_steps, ierr, errmsg)
    s%error_code = ierr
  end subroutine api_advance

  !> Splits the run over the ranks of the MPI communicator with Fortran handle `comm` (mpi4py:
  !> comm.py2f()), after api_setup, every rank holding the same particles (sph_parallel). The
  !> particle arrays are re-allocated at every rebuild: views taken before a call are stale after it.
  subroutine api_parallel_start(s, comm, slabs_x, ierr, errmsg)
    type(solver_t), intent(inout) :: s
    integer, intent(in) :: comm
    integer, intent(in) :: slabs_x   !< ranks along x (0: chosen; the rest split y, in 3D)
    integer, intent(out) :: ierr
    character(len=512), intent(out) :: errmsg
    integer :: depth
    ierr = 0
    errmsg = ''
    if (s%ready /= 1) then
      ierr = 1; errmsg = 'parallel start: call setup first'; return
    end if
    depth = 1
    if (s%probes%active == 1) then
      if (any(s%probes%kind(1:s%probes%n) == probe_wave)) depth = 2
    end if
    call parallel_start(s%par, comm, s%grid, s%particles, depth, slabs_x, ierr, errmsg)
    ! each probe is sampled by the rank whose slab holds it
    if (ierr == 0) call solver_assign_probes(s)
  end subroutine api_parallel_start

  !> info = [built with MPI (0/1), decomposed (0/1), rank, ranks, particles advanced here,
  !> halo copies here, rebuilds so far, rebalances so far, ranks along x, ranks along y].
  subroutine api_parallel_info(s, info)
    type(solver_t), intent(in) :: s
    integer, intent(inout) :: info(10)
    info(1) = merge(1, 0, transport_built_with_mpi)
    info(2) = merge(1, 0, s%par%active)
    info(3) = s%par%t%rank
    info(4) = s%par%t%nranks
    info(5) = s%particles%n
    info(6) = 0
    if (s%par%active) then
      info(5) = parallel_owned_count(s%particles)
      info(6) = s%particles%n - info(5)
    end if
    info(7) = s%par%rebuilds
    info(8) = s%par%rebalances
    info(9) = s%par%px
    info(10) = s%par%py
  end subroutine api_parallel_info

  !> Wall seconds of this rank in the messages since the start: reductions, particle messages
  !> (halo refresh and migration), and the rebuilds' packing and sorting around them.
  subroutine api_parallel_seconds(s, out)
    type(solver_t), intent(in) :: s
    real(wp), intent(inout) :: out(3)
    out(1:2) = transport_seconds
    out(3) = s%par%rebuild_seconds
  end subroutine api_parallel_seconds

  !> The neighbour cell of each local particle at the last rebuild (sph_parallel): the owned
  !> particles of all ranks, merged stably by it, are in the one-process order (outputs, checkpoints).
  subroutine api_parallel_cells(s, cells, ierr, errmsg)
    type(solver_t), intent(in) :: s
    integer, intent(inout) :: cells(:)
    integer, intent(out) :: ierr
    character(len=512), intent(out) :: errmsg
    ierr = 0
    errmsg = ''
    if (.not. s%par%active .or. size(cells) /= s%particles%n) then
      ierr = 1; errmsg = 'parallel cells: the run is not decomposed, or the array does not have one entry per particle'
      return
    end if
    cells = s%par%cell(1:s%particles%n)
  end subroutine api_parallel_cells

  !> Fluid diagnostics: mass, kinetic energy, potential energy (-m g.r), momentum(3),
  !> max speed, min and max density, particle count, boundary mass, max |acc|. The sums are
  !> exact fixed-point sums (sph_exact_sum), the same on any number of ranks and threads.
  subroutine api_diagnostics(s, out, ierr, errmsg)
    type(solver_t), intent(in) :: s
    real(wp), intent(inout) :: out(:)
    integer, intent(out) :: ierr
    character(len=512), intent(out) :: errmsg
    integer :: i, d
    real(wp) :: v2, extremes(4)
    ! the exact sums: mass, kinetic and potential energy, momentum (dim), the boundary mass
    integer, parameter :: sum_mass = 1, sum_kinetic = 2, sum_potential = 3, sum_momentum = 3, sum_boundary = 8
    integer(fixed_kind) :: sums(8)

    ierr = 0
    errmsg = ''
    if (size(out) < n_diagnostics) then
      ierr = 1; write (errmsg, '(a,i0,a,i0)') 'diagnostics array has size ', size(out), ', needs ', n_diagnostics
      return
    end if
    out(1:n_diagnostics) = 0.0_wp
    out(diag_rho_min) = huge(1.0_wp)
    out(diag_rho_max) = -huge(1.0_wp)
    sums = 0
    associate (p => s%particles)
      do i = 1, p%n
        if (p%ghost(i) /= 0) cycle
        if (p%kind(i) /= kind_fluid) then
          sums(sum_boundary) = sums(sum_boundary) + to_fixed(p%mass(i))
          cycle
        end if
        v2 = sum(p%vel(:, i)**2)
        sums(sum_mass) = sums(sum_mass) + to_fixed(p%mass(i))
        sums(sum_kinetic) = sums(sum_kinetic) + to_fixed(0.5_wp * p%mass(i) * v2)
        sums(sum_potential) = sums(sum_potential) + to_fixed(-p%mass(i) * sum(s%opt%gravity(1:p%dim) * p%pos(:, i)))
        do d = 1, p%dim
          sums(sum_momentum + d) = sums(sum_momentum + d) + to_fixed(p%mass(i) * p%vel(d, i))
        end do
        out(diag_max_speed) = max(out(diag_max_speed), sqrt(v2))
        out(diag_rho_min) = min(out(diag_rho_min), p%rho(i))
        out(diag_rho_max) = max(out(diag_rho_max), p%rho(i))
        out(diag_n_fluid) = out(diag_n_fluid) + 1.0_wp
        out(diag_max_acceleration) = max(out(diag_max_acceleration), sqrt(sum(p%acc(:, i)**2)))
      end do
    end associate
    call exact_sum_reduce(s%par%t, size(sums), sums)
    out(diag_mass) = from_fixed(sums(sum_mass))
    out(diag_kinetic_energy) = from_fixed(sums(sum_kinetic))
    out(diag_potential_energy) = from_fixed(sums(sum_potential))
    out(diag_momentum_x) = from_fixed(sums(sum_momentum + 1))
    out(diag_momentum_y) = from_fixed(sums(sum_momentum + 2))
    out(diag_momentum_z) = from_fixed(sums(sum_momentum + 3))
    out(diag_boundary_mass) = from_fixed(sums(sum_boundary))
    extremes = [out(diag_max_speed), -out(diag_rho_min), out(diag_rho_max), out(diag_max_acceleration)]
    call transport_max(s%par%t, extremes)
    out(diag_max_speed) = extremes(1); out(diag_rho_min) = -extremes(2); out(diag_rho_max) = extremes(3)
    out(diag_max_acceleration) = extremes(4)
    v2 = out(diag_n_fluid)
    if (s%par%active) then
      ! the fluid count, exact as an integer sum
      sums(1) = int(v2, fixed_kind)
      call exact_sum_reduce(s%par%t, 1, sums(1:1))
      out(diag_n_fluid) = real(sums(1), wp)
    end if
  end subroutine api_diagnostics

  !> Kernel W and F = (1/r) dW/dr at distances r (for tests and plots).
  subroutine api_kernel_eval(kind, dim, h, r, w, f, ierr, errmsg)
    integer, intent(in) :: kind, dim
    real(wp), intent(in) :: h
    real(wp), intent(in) :: r(:)
    real(wp), intent(inout) :: w(:), f(:)
    integer, intent(out) :: ierr
    character(len=512), intent(out) :: errmsg
    type(kernel_t) :: ker
    integer :: i
    if (size(w) /= size(r) .or. size(f) /= size(r)) then
      ierr = 1; errmsg = 'api_kernel_eval: r, w and f must have the same size'; return
    end if
    call kernel_init(ker, kind, dim, h, ierr, errmsg)
    if (ierr /= 0) return
    do i = 1, size(r)
      call kernel_eval(ker, r(i), w(i), f(i))
    end do
  end subroutine api_kernel_eval

  !> Sets the bed drag profile a_f(z) [1/m] on uniformly spaced heights z [m].
  subroutine api_set_drag_profile(s, z, af, ierr, errmsg)
    type(solver_t), intent(inout) :: s
    real(wp), intent(in) :: z(:), af(:)
    integer, intent(out) :: ierr
    character(len=512), intent(out) :: errmsg
    call roughness_set_profile(s%roughness, z, af, ierr, errmsg)
  end subroutine api_set_drag_profile

  !> Sets the number of OpenMP threads (n >= 1).
  subroutine api_set_num_threads(n, ierr, errmsg)
    integer, intent(in) :: n
    integer, intent(out) :: ierr
    character(len=512), intent(out) :: errmsg
    ierr = 0
    errmsg = ''
    if (n < 1) then
      ierr = 1; write (errmsg, '(a,i0,a)') 'invalid threads = ', n, ': must be >= 1'; return
    end if
    !$ call omp_set_num_threads(n)
  end subroutine api_set_num_threads

  !> Number of OpenMP threads the next parallel loop may use.
  integer function api_max_threads()
    api_max_threads = 1
    !$ api_max_threads = omp_get_max_threads()
  end function api_max_threads

  !> Checkpoints: the positions at the last neighbour-list build (dim, n), in the core's
  !> order; valid = 0 while no list has been built yet.
  subroutine api_get_neighbour_reference(s, pos_ref, valid, ierr, errmsg)
    type(solver_t), intent(in) :: s
    real(wp), intent(inout) :: pos_ref(:,:)
    integer, intent(out) :: valid
    integer, intent(out) :: ierr
    character(len=512), intent(out) :: errmsg
    ierr = 0
    errmsg = ''
    valid = 0
    if (size(pos_ref, 1) /= s%particles%dim .or. size(pos_ref, 2) /= s%particles%n) then
      ierr = 1; errmsg = 'api_get_neighbour_reference: pos_ref must have shape (dim, n)'; return
    end if
    if (s%ready /= 1) then
      ierr = 1; errmsg = 'the solver is not set up: call setup first'; return
    end if
    if (.not. s%grid%list_valid) return
    valid = 1
    pos_ref = s%grid%pos_build(:, 1:s%particles%n)
  end subroutine api_get_neighbour_reference

  !> Checkpoints: rebuilds the neighbour list from the positions of its last build, after the
  !> particle arrays were restored in the core's order (see grid_restore_list).
  subroutine api_restore_neighbour_list(s, pos_ref, ierr, errmsg)
    type(solver_t), intent(inout) :: s
    real(wp), intent(in) :: pos_ref(:,:)
    integer, intent(out) :: ierr
    character(len=512), intent(out) :: errmsg
    if (s%ready /= 1) then
      ierr = 1; errmsg = 'the solver is not set up: call setup first'; return
    end if
    call grid_restore_list(s%grid, s%particles, pos_ref, ierr, errmsg)
  end subroutine api_restore_neighbour_list

  !> Checkpoints: sets the simulated time, the next and last steps and the step count.
  subroutine api_set_clock(s, time, dt, dt_last, step, ierr, errmsg)
    type(solver_t), intent(inout) :: s
    real(wp), intent(in) :: time, dt, dt_last
    integer, intent(in) :: step
    integer, intent(out) :: ierr
    character(len=512), intent(out) :: errmsg
    ierr = 0
    errmsg = ''
    if (.not. (time >= 0.0_wp .and. time <= huge(1.0_wp))) then
      ierr = 1; write (errmsg, '(a,es12.5,a)') 'invalid time = ', time, ': must be finite and >= 0'; return
    end if
    if (.not. (dt > 0.0_wp .and. dt <= huge(1.0_wp)) .or. .not. (dt_last >= 0.0_wp .and. dt_last <= huge(1.0_wp))) then
      ierr = 1; write (errmsg, '(a,es12.5,a,es12.5,a)') 'invalid dt = ', dt, ' or dt_last = ', dt_last, &
        ': dt must be > 0 and dt_last >= 0'; return
    end if
    if (step < 0) then
      ierr = 1; write (errmsg, '(a,i0,a)') 'invalid step = ', step, ': must be >= 0'; return
    end if
    s%time = time
    s%dt = dt
    s%dt_last = dt_last
    s%step = step
  end subroutine api_set_clock

  !> Defines the probes: n probes of the given kinds (sph_probes: 1 velocity, 2 wave,
  !> 3 pressure), probe k's position in xyz(3*(k-1)+1 : 3*(k-1)+coords) (dim coordinates for a
  !> point, dim-1 for a wave probe), sampled every `interval` s from t_start on; sampling volume
  !> diameter x height [m]; lowpass [Hz] (0: off) and the free-surface threshold of div r.
  !> n_cols: the values per sample row (api_probes_take).
  subroutine api_probes_setup(s, n, kinds, xyz, interval, t_start, diameter, height, &
                              lowpass, threshold, n_cols, ierr, errmsg)
    type(solver_t), intent(inout) :: s
    integer, intent(in) :: n
    integer, intent(in) :: kinds(:)
    real(wp), intent(in) :: xyz(:)
    real(wp), intent(in) :: interval, t_start, diameter, height, lowpass, threshold
    integer, intent(out) :: n_cols
    integer, intent(out) :: ierr
    character(len=512), intent(out) :: errmsg
    n_cols = 0
    if (s%ready /= 1) then
      ierr = 1; errmsg = 'probes: the solver is not set up (call setup first)'; return
    end if
    call probes_setup(s%probes, s%opt, n, kinds, xyz, interval, t_start, diameter, height, &
                      lowpass, threshold, n_cols, ierr, errmsg)
  end subroutine api_probes_setup

  !> Number of probe samples taken and not yet copied out by api_probes_take.
  subroutine api_probes_pending(s, count, ierr, errmsg)
    type(solver_t), intent(in) :: s
    integer, intent(out) :: count
    integer, intent(out) :: ierr
    character(len=512), intent(out) :: errmsg
    ierr = 0
    errmsg = ''
    count = s%probes%count
  end subroutine api_probes_pending

  !> Copies the pending samples out, oldest first, and forgets them: times, steps, then per
  !> sample the n_cols values of the probes (probe after probe, in their order of definition).
  subroutine api_probes_take(s, times, steps, values, ierr, errmsg)
    type(solver_t), intent(inout) :: s
    real(wp), intent(inout) :: times(:), steps(:), values(:)
    integer, intent(out) :: ierr
    character(len=512), intent(out) :: errmsg
    call probes_take(s%probes, times, steps, values, ierr, errmsg)
  end subroutine api_probes_take

  !> Samples every probe now (tests, post-processing). May re-sort the particles by cell, as
  !> the next force evaluation would; their values are not changed.
  subroutine api_probes_sample_now(s, ierr, errmsg)
    type(solver_t), intent(inout) :: s
    integer, intent(out) :: ierr
    character(len=512), intent(out) :: errmsg
    ierr = 0
    errmsg = ''
    if (s%ready /= 1 .or. s%probes%active /= 1) then
      ierr = 1; errmsg = 'probes: set up the solver and define probes before sampling'; return
    end if
    call solver_update_grid(s)
    call probes_sample(s%probes, s%particles, s%grid, s%kernel, s%time, s%step, s%par%t)
  end subroutine api_probes_sample_now

  !> Makes the neighbour list valid for the current positions (collective in a decomposed run,
  !> where it may move particles between ranks: the local count can change).
  subroutine api_update_grid(s, ierr, errmsg)
    type(solver_t), intent(inout) :: s
    integer, intent(out) :: ierr
    character(len=512), intent(out) :: errmsg
    ierr = 0
    errmsg = ''
    if (s%ready /= 1) then
      ierr = 1; errmsg = 'update grid: the solver is not set up (call setup first)'; return
    end if
    call solver_update_grid(s)
  end subroutine api_update_grid

  !> div r at every particle (core order; free-surface particles have div r < ~1.5 in 2D).
  !> May re-sort the particles by cell, as api_probes_sample_now.
  subroutine api_free_surface_divergence(s, divr, ierr, errmsg)
    type(solver_t), intent(inout) :: s
    real(wp), intent(inout) :: divr(:)
    integer, intent(out) :: ierr
    character(len=512), intent(out) :: errmsg
    ierr = 0
    errmsg = ''
    if (s%ready /= 1) then
      ierr = 1; errmsg = 'free surface: the solver is not set up (call setup first)'; return
    end if
    ! (collective in a decomposed run: the halo copies are refreshed, or the list rebuilt, which
    ! changes the local count: api_update_grid first, then size divr)
    call solver_update_grid(s)
    if (size(divr) /= s%particles%n) then
      ierr = 1; write (errmsg, '(a,i0,a,i0)') 'free surface: divr has size ', size(divr), ', needs ', s%particles%n
      return
    end if
    call free_surface_divergence(s%particles, s%grid, s%kernel, divr)
  end subroutine api_free_surface_divergence

  !> Checkpoints: the probes' carried-over state: the index of the next scheduled sample
  !> (next_time = start + next_k * interval) and, per probe, the low-pass filter memory
  !> fstate = x(n-1), x(n-2), y(n-1), y(n-2) (4 values per probe; used by wave probes) and
  !> fstarted (1 once the filter has seen a finite sample). Refused while samples are pending: take them first,
  !> so that a checkpoint never holds samples the probe file does not.
  subroutine api_probes_get_state(s, next_k, next_time, fstate, fstarted, ierr, errmsg)
    type(solver_t), intent(in) :: s
    integer, intent(out) :: next_k
    real(wp), intent(out) :: next_time
    real(wp), intent(inout) :: fstate(:)
    integer, intent(inout) :: fstarted(:)
    integer, intent(out) :: ierr
    character(len=512), intent(out) :: errmsg
    integer :: nw
    ierr = 0
    errmsg = ''
    next_k = 0
    next_time = 0.0_wp
    call check_probe_state(s, size(fstate), size(fstarted), ierr, errmsg)
    if (ierr /= 0) return
    nw = s%probes%n
    if (s%probes%count /= 0) then
      ierr = 1; write (errmsg, '(a,i0,a)') 'probes state: ', s%probes%count, &
        ' samples are pending: take them (api_probes_take) before saving the state'; return
    end if
    next_k = s%probes%next_k
    next_time = s%probes%t0 + real(s%probes%next_k, wp) * s%probes%interval
    fstate = reshape(s%probes%fstate(:, 1:max(1, nw)), [4 * max(1, nw)])
    fstarted = s%probes%fstarted(1:max(1, nw))
  end subroutine api_probes_get_state

  !> Checkpoints: restores what api_probes_get_state returned (probes defined by the same
  !> case); the pending-sample buffer is emptied.
  subroutine api_probes_set_state(s, next_k, fstate, fstarted, ierr, errmsg)
    type(solver_t), intent(inout) :: s
    integer, intent(in) :: next_k
    real(wp), intent(in) :: fstate(:)
    integer, intent(in) :: fstarted(:)
    integer, intent(out) :: ierr
    character(len=512), intent(out) :: errmsg
    integer :: nw
    ierr = 0
    errmsg = ''
    call check_probe_state(s, size(fstate), size(fstarted), ierr, errmsg)
    if (ierr /= 0) return
    nw = s%probes%n
    if (next_k < 0 .or. any(fstarted < 0) .or. any(fstarted > 1)) then
      ierr = 1; write (errmsg, '(a,i0,a)') 'probes state: next_k = ', next_k, &
        ' must be >= 0 and fstarted 0 or 1'; return
    end if
    s%probes%next_k = next_k
    s%probes%fstate(:, 1:max(1, nw)) = reshape(fstate, [4, max(1, nw)])
    s%probes%fstarted(1:max(1, nw)) = fstarted
    s%probes%count = 0
  end subroutine api_probes_set_state

  !> Checkpoints: probes must be defined and the state arrays sized 4 and 1 per wave probe.
  subroutine check_probe_state(s, n_fstate, n_fstarted, ierr, errmsg)
    type(solver_t), intent(in) :: s
    integer, intent(in) :: n_fstate, n_fstarted
    integer, intent(out) :: ierr
    character(len=512), intent(out) :: errmsg
    integer :: nw
    ierr = 0
    errmsg = ''
    if (s%probes%active /= 1) then
      ierr = 1; errmsg = 'probes: no probes are defined'; return
    end if
    nw = max(1, s%probes%n)
    if (n_fstate /= 4 * nw .or. n_fstarted /= nw) then
      ierr = 1; write (errmsg, '(a,i0,a,i0,a)') 'probes state: fstate must hold ', 4 * nw, &
        ' values and fstarted ', nw, ' (4 and 1 per probe, at least one)'
    end if
  end subroutine check_probe_state

end module sph_api
