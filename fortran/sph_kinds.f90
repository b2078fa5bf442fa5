!> Working precision and shared constants of the sphysics_rough core.
module sph_kinds
  use, intrinsic :: iso_fortran_env, only: real32, real64, int64
  ! the error codes every core routine returns in ierr (0: success), from the core manifest
  ! (python/sphysics_rough/model/core_manifest.toml), which maps each to a Python exception
  use sph_manifest, only: err_input, err_nonfinite, err_density, err_domain, err_dt_collapse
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
end module sph_kinds
