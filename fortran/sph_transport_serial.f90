!> The one-process build of sph_transport (meson found no MPI, or option mpi = disabled):
!> the same interface, every collective over one rank. Asking it for a communicator fails with
!> the reason, so a user who launched mpirun on a serial build hears why.
module sph_transport
  use sph_kinds, only: wp
  use, intrinsic :: iso_fortran_env, only: int64
  implicit none
  private
  public :: transport_t, transport_open, transport_max, transport_sum_int64, transport_alltoallv, &
            transport_bcast_int, transport_bcast_text, transport_built_with_mpi
  public :: transport_seconds, transport_sum_disjoint

  type transport_t
    integer :: handle = -1
    integer :: rank = 0
    integer :: nranks = 1
  end type transport_t

  logical, parameter :: transport_built_with_mpi = .false.
  real(wp), save :: transport_seconds(2) = 0.0_wp

contains

  subroutine transport_open(t, handle, ierr)
    type(transport_t), intent(out) :: t
    integer, intent(in) :: handle
    integer, intent(out) :: ierr
    t%handle = handle
    ierr = 2   ! built without MPI
  end subroutine transport_open

  subroutine transport_max(t, x)
    type(transport_t), intent(in) :: t
    real(wp), intent(inout) :: x(:)
  end subroutine transport_max

  subroutine transport_sum_int64(t, a)
    type(transport_t), intent(in) :: t
    integer(int64), intent(inout) :: a(:)
  end subroutine transport_sum_int64



  subroutine transport_bcast_int(t, a, root)
    type(transport_t), intent(in) :: t
    integer, intent(inout) :: a(:)
    integer, intent(in) :: root
  end subroutine transport_bcast_int

  subroutine transport_alltoallv(t, rec, send, scount, recv, rcount)
    type(transport_t), intent(in) :: t
    integer, intent(in) :: rec
    real(wp), intent(in) :: send(:, :)
    integer, intent(in) :: scount(:)
    real(wp), allocatable, intent(inout) :: recv(:, :)
    integer, intent(out) :: rcount(:)
    rcount(1) = scount(1)
    if (allocated(recv)) deallocate(recv)
    allocate(recv(rec, max(1, scount(1))))
    if (scount(1) > 0) recv(:, 1:scount(1)) = send(:, 1:scount(1))
  end subroutine transport_alltoallv

  subroutine transport_bcast_text(t, text, root)
    type(transport_t), intent(in) :: t
    character(len=*), intent(inout) :: text
    integer, intent(in) :: root
  end subroutine transport_bcast_text

  subroutine transport_sum_disjoint(t, x)
    type(transport_t), intent(in) :: t
    real(wp), intent(inout) :: x(:)
  end subroutine transport_sum_disjoint

end module sph_transport
