!> Wall-clock time spent in each phase of a time step, accumulated over a run, so that a
!> benchmark can say where the time goes (tools/bench.py). Each phase is timed around a whole
!> (parallel) routine from the serial code between them: two clock reads per phase call, about
!> 0.1 microsecond, nothing inside the pair loops.
module sph_timers
  use sph_kinds, only: wp
  !$ use omp_lib, only: omp_get_wtime
  implicit none
  private
  public :: n_phases, phase_names_csv, wall_seconds
  public :: phase_neighbours, phase_wall_velocity, phase_pair_forces, phase_sps, phase_body_forces
  public :: phase_integrate, phase_shifting, phase_density_relax, phase_density_filter, phase_checks
  public :: phase_probes

  integer, parameter :: phase_neighbours = 1     !< grid_update: displacement check, re-sort, list build
  integer, parameter :: phase_wall_velocity = 2  !< no-slip ghost velocity of the walls
  integer, parameter :: phase_pair_forces = 3    !< the pair loop (continuity, momentum, XSPH, gradients)
  integer, parameter :: phase_sps = 4            !< strain rate, eddy viscosity and SPS stress (per particle)
  integer, parameter :: phase_body_forces = 5    !< gravity, drag, pressure split
  integer, parameter :: phase_integrate = 6      !< integrator updates, equation of state, time-step limit
  integer, parameter :: phase_shifting = 7       !< particle shifting
  integer, parameter :: phase_density_relax = 8  !< density relaxation towards the spacing
  integer, parameter :: phase_density_filter = 9 !< Shepard / MLS density filters
  integer, parameter :: phase_checks = 10        !< domain wrap and the health check
  integer, parameter :: phase_probes = 11        !< virtual instruments
  integer, parameter :: n_phases = 11
  !> the names, in phase order (the Python side splits at the commas)
  character(len=*), parameter :: phase_names_csv = 'neighbours,wall_velocity,pair_forces,sps,body_forces,' // &
    'integrate,shifting,density_relax,density_filter,checks,probes'

contains

  !> Wall-clock seconds from an arbitrary origin.
  real(wp) function wall_seconds()
    integer(8) :: count, rate
    !$ wall_seconds = omp_get_wtime()
    !$ return
    call system_clock(count, rate)
    wall_seconds = real(count, wp) / real(rate, wp)
  end function wall_seconds

end module sph_timers
