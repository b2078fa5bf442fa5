!> Working precision and shared constants of the sphysics_rough core.
module sph_kinds
  use, intrinsic :: iso_fortran_env, only: real64, int64
  implicit none
  private
  public :: wp, i8, pi, errmsg_len, max_dim

  !> One working precision for every real in the core (mirrored in fortran/kind_map).
  integer, parameter :: wp = real64
  !> Integer kind for step counters.
  integer, parameter :: i8 = int64
  !> Length of error messages returned to Python.
  integer, parameter :: errmsg_len = 512
  !> Largest spatial dimension supported.
  integer, parameter :: max_dim = 3
  real(wp), parameter :: pi = 3.14159265358979323846264338327950288_wp
end module sph_kinds
