!> Working precision and shared constants of the sphysics_rough core.
module sph_kinds
  use, intrinsic :: iso_fortran_env, only: real32, real64, int64
  implicit none
  private
  public :: wp, sp, i8, pi, errmsg_len, max_dim
  public :: err_input, err_nonfinite, err_density, err_domain, err_dt_collapse

  !> One working precision for every real in the core (mirrored in fortran/kind_map).
  integer, parameter :: wp = real64
  !> The pair loops' optional single precision (physics.pair_precision = "single": sph_rates_body.inc).
  integer, parameter :: sp = real32
  !> Integer kind for step counters.
  integer, parameter :: i8 = int64
  !> Length of error messages returned to Python.
  integer, parameter :: errmsg_len = 512
  !> Largest spatial dimension supported.
  integer, parameter :: max_dim = 3
  real(wp), parameter :: pi = 3.14159265358979323846264338327950288_wp
  !> The error codes every core routine returns in ierr (0: success); Python maps each to an
  !> exception class (sphysics_rough.errors). Codes 2-5 end a run: the state failed its check.
  integer, parameter :: err_input = 1        !< bad input: options, sizes, a missing specialisation
  integer, parameter :: err_nonfinite = 2    !< a non-finite position, velocity or density
  integer, parameter :: err_density = 3      !< a density outside [rho_min_ratio, rho_max_ratio] rho0
  integer, parameter :: err_domain = 4       !< a particle outside the domain on a closed axis
  integer, parameter :: err_dt_collapse = 5  !< the variable time step fell below dt_min
end module sph_kinds
